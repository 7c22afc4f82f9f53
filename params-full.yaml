# The full profile: the whole sim/ task stream, one task per stage, every method (three seeds
# for the main table's, one for the ablations and multitask): 16 runs.
# Model and training budget are the ones measured to learn lift (85-90 %) and pick-place-can
# (60 %) in the 3-task runs (docs/RESULTS.md). The policy observes the two cameras, the robot
# state and the object state (`state: robot+objects`): with images and the robot state alone
# er-s0's diagonal of R was >= 50 % for 3 of 9 tasks, and more demos, steps, parameters or
# 84 px did not lift a pick-place task out of 30-45 %; the object state with its position
# relative to the end effector raised pick-place-milk alone from 30 to 65 % and er-s0's
# diagonal to >= 50 % on 5 of 9 tasks. Measured on 2 cores for er-s0: record ~22 min (225
# demos), annotate ~10 s, training 35 min (~3.9 min per stage), evaluation 18 min: ~55 min
# per run, ~14 h for the 16.
# Run it run by run, seed 0 of the main table first (docs/results/history/full-profile.md):
#   cp params-full.yaml params.yaml
#   for run in er-s0 sce-s0 sequential-s0 task-moe-s0 ...; do dvc repro evaluate@$run; done
#   dvc repro
# A finished run's small results (metrics.json, stages.json, config.yaml, plots/R.png) are copied
# to docs/results/full/<run>/, because a new working session starts from a clean clone without
# the DVC cache; `sce-report docs/results/full/*` makes the table from them.

record:
  tasks: lift,stack,pick-place-can,pick-place-milk,pick-place-bread,pick-place-cereal,nut-assembly-round,nut-assembly-square,door
  pretrain_tasks: ""   # recorded too, for runs with `--pretrain-tasks` in their options; "" none
  demos_per_task: 25
  image_size: 64
  cameras: agentview,eye_in_hand
  format: hdf5
  seed: 0
  state: robot+objects  # the policy also observes the objects' poses (docs/RESULTS.md)

annotate:
  workers: 2
  state: robot+objects  # observation.state = robot state, then the recorded object poses
  skill_names: object

train:
  threads: null         # the cores idle when training starts (train/cores.py)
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
    trainable: all        # every method trains every parameter at every stage (docs/TRAINING.md)
    checkpoint_every: 250

evaluate:
  episodes: 5          # per task and stage; 3 seeds give 15 per method and cell
  final_episodes: 12   # the last stage: Final SR's 95 % interval within +-10 for one seed
  workers: 2

# Three seeds for the methods of the paper's main table, one for the ablations and the
# multitask upper bound: 16 runs, seed 0 of the main table first.
runs:
  er-s0: {method: er, seed: 0, options: ""}
  sce-s0: {method: sce, seed: 0, options: ""}
  sequential-s0: {method: sequential, seed: 0, options: ""}
  task-moe-s0: {method: task-moe, seed: 0, options: ""}
  sce-no-csg-s0: {method: sce-no-csg, seed: 0, options: ""}
  sce-no-teb-s0: {method: sce-no-teb, seed: 0, options: ""}
  sce-no-eeb-s0: {method: sce-no-eeb, seed: 0, options: ""}
  multitask-s0: {method: multitask, seed: 0, options: ""}
  er-s1: {method: er, seed: 1, options: ""}
  sce-s1: {method: sce, seed: 1, options: ""}
  sequential-s1: {method: sequential, seed: 1, options: ""}
  task-moe-s1: {method: task-moe, seed: 1, options: ""}
  er-s2: {method: er, seed: 2, options: ""}
  sce-s2: {method: sce, seed: 2, options: ""}
  sequential-s2: {method: sequential, seed: 2, options: ""}
  task-moe-s2: {method: task-moe, seed: 2, options: ""}
