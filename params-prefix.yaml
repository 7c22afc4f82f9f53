# The 5-stage prefix of the full profile (lift, stack, pick-place-can, pick-place-milk,
# pick-place-bread) with its demos, model and budget, for the two measurements of issue 25 that
# choose the full profile's settings (docs/RESULTS.md):
# - the regime: er's NBT against steps per stage and replay size (does er forget here at all?);
# - routing in training: sce routed by the label, the prediction or a schedule, and with p
#   detached, to choose model.train_routing and model.detach_skill_probs.
# Every run differs from the train section only by its `options`. ~30 min per run on 2 cores
# (5 stages of 3000 steps, 15 cells of 5 episodes), ~5 h for the 10:
#   cp params-prefix.yaml params.yaml && dvc repro

record:
  tasks: lift,stack,pick-place-can,pick-place-milk,pick-place-bread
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

runs:
  # the regime: steps per stage (3000 is the full profile's) and replay demos per earlier task
  er-steps1500-s0: {method: er, seed: 0, options: "--set optim.steps_per_stage=1500"}
  er-s0: {method: er, seed: 0, options: ""}
  er-steps6000-s0: {method: er, seed: 0, options: "--set optim.steps_per_stage=6000"}
  er-replay1-s0: {method: er, seed: 0, options: "--set data.replay_per_task=1"}
  er-replay2-s0: {method: er, seed: 0, options: "--set data.replay_per_task=2"}
  sequential-s0: {method: sequential, seed: 0, options: ""}
  # routing of the execution experts in training, and p detached from the flow loss
  sce-s0: {method: sce, seed: 0, options: ""}
  sce-predicted-s0: {method: sce, seed: 0, options: "--set model.train_routing=predicted"}
  sce-schedule-s0: {method: sce, seed: 0, options: "--set model.train_routing=schedule"}
  sce-detach-s0: {method: sce, seed: 0, options: "--set model.detach_skill_probs=true"}
