# The full profile: the whole sim/ task stream, one task per stage, every method (three seeds
# for the main table's, one for the ablations and multitask).
# Run it with `cp params-full.yaml params.yaml && dvc repro` (DVC's cache keeps finished
# stages, so it continues across sessions). Model and budget are the ones measured to learn
# lift (85-90 %) and pick-place-can (60 %) here (docs/RESULTS.md): a 3-task run of this size
# took 13-15 min with 10 episodes per task; estimated ~25 min of training and ~45-60 min of
# evaluation per 9-task run, ~1.4 h per run.

record:
  tasks: lift,stack,pick-place-can,pick-place-milk,pick-place-bread,pick-place-cereal,nut-assembly-round,nut-assembly-square,door
  demos_per_task: 25
  image_size: 64
  cameras: agentview,eye_in_hand
  format: hdf5
  seed: 0

annotate:
  workers: 2

train:
  threads: 2
  data:
    chunk: 8
    replay_per_task: 5
    heldout_per_task: 2
    augment_shift: 0      # random shift in px; 0 measured best here (docs/TRAINING.md)
  model:
    hidden: 64
    layers: 2
    heads: 4
    vision_channels: 16
    adapter_dim: 16
    transition_experts: 4
  optim:
    steps_per_stage: 3000
    batch_size: 64
    lr: 0.001
    warmup_steps: 100
    skill_weight: 0.1
    trainable: adapters
    checkpoint_every: 250

evaluate:
  episodes: 10
  workers: 2

# Three seeds for the methods of the paper's main table, one for the ablations and the
# multitask upper bound: 16 runs.
runs:
  sequential-s0: {method: sequential, seed: 0}
  sequential-s1: {method: sequential, seed: 1}
  sequential-s2: {method: sequential, seed: 2}
  er-s0: {method: er, seed: 0}
  er-s1: {method: er, seed: 1}
  er-s2: {method: er, seed: 2}
  task-moe-s0: {method: task-moe, seed: 0}
  task-moe-s1: {method: task-moe, seed: 1}
  task-moe-s2: {method: task-moe, seed: 2}
  sce-s0: {method: sce, seed: 0}
  sce-s1: {method: sce, seed: 1}
  sce-s2: {method: sce, seed: 2}
  sce-no-csg-s0: {method: sce-no-csg, seed: 0}
  sce-no-teb-s0: {method: sce-no-teb, seed: 0}
  sce-no-eeb-s0: {method: sce-no-eeb, seed: 0}
  multitask-s0: {method: multitask, seed: 0}
