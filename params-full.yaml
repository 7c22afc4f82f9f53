# The full profile: the whole sim/ task stream, one task per stage, every method (three seeds
# for the main table's, one for the ablations and multitask): 16 runs.
# Model and training budget are the ones measured to learn lift (85-90 %) and pick-place-can
# (60 %) in the 3-task runs (docs/RESULTS.md). Measured on 2 cores for er-s0: record 28 min
# (225 demos), annotate 8 s, training 39.5 min (~4.3 min per stage), evaluation 53 min (every
# step drawn, cores shared with the test suite; the evaluator now draws one step in 8): ~1-1.5 h
# per run. er-s0's diagonal of R is >= 50 % for only 3 of the 9 tasks (stack and the nut
# assemblies 0 %), below the size this profile must reach before its other runs are worth it.
# Single-task probes on pick-place-milk (docs/RESULTS.md) stayed at 30-45 % with 48 demos,
# 6000 steps, a 1.12 M-parameter model or 84 px, so this stays the cheapest measured size.
# Run it run by run, seed 0 of the main table first (docs/RESULTS.md, "The full profile"):
#   cp params-full.yaml params.yaml
#   for run in er-s0 sce-s0 sequential-s0 task-moe-s0 ...; do dvc repro evaluate@$run; done
#   dvc repro
# A finished run's small results (metrics.json, stages.json, config.yaml, plots/R.png) are copied
# to docs/results/full/<run>/, because a new working session starts from a clean clone without
# the DVC cache; `sce-report docs/results/full/*` makes the table from them.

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
  episodes: 5        # per task and stage; 3 seeds give 15 per method and cell
  workers: 2

# Three seeds for the methods of the paper's main table, one for the ablations and the
# multitask upper bound: 16 runs, seed 0 of the main table first.
runs:
  er-s0: {method: er, seed: 0}
  sce-s0: {method: sce, seed: 0}
  sequential-s0: {method: sequential, seed: 0}
  task-moe-s0: {method: task-moe, seed: 0}
  sce-no-csg-s0: {method: sce-no-csg, seed: 0}
  sce-no-teb-s0: {method: sce-no-teb, seed: 0}
  sce-no-eeb-s0: {method: sce-no-eeb, seed: 0}
  multitask-s0: {method: multitask, seed: 0}
  er-s1: {method: er, seed: 1}
  sce-s1: {method: sce, seed: 1}
  sequential-s1: {method: sequential, seed: 1}
  task-moe-s1: {method: task-moe, seed: 1}
  er-s2: {method: er, seed: 2}
  sce-s2: {method: sce, seed: 2}
  sequential-s2: {method: sequential, seed: 2}
  task-moe-s2: {method: task-moe, seed: 2}
