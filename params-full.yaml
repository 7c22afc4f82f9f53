# The full profile: the whole sim/ task stream, one task per stage, every method, three seeds.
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

methods: [sequential, er, task-moe, sce, sce-no-csg, sce-no-teb, sce-no-eeb, multitask]
seeds: [0, 1, 2]
