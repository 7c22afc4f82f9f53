# The LIBERO-Goal profile: the paper's protocol on its own benchmark (docs/LIBERO.md,
# docs/RESULTS.md). Ten stages in LIBERO's benchmark order, one task each, 5 replay demos per
# earlier task, evaluation from LIBERO's fixed initial states at its 600-step horizon.
# Needs the libero extra (`make setup-libero`). Run it with
#   cp params-libero.yaml params.yaml && dvc repro
# Sized for 2 CPU cores (measured runtime in docs/results/history/libero-goal.md). What sizes it: LIBERO's kitchen
# renders at ~22 steps/s with one 64 px camera, ~14 with two, ~78 with none, so a failed
# 600-step episode costs ~30 s; evaluation is 55 task-stage cells (the lower triangle of R).

record:
  # Comma-separated; the spaces YAML folds in are stripped.
  tasks: >-
    libero-goal.open-the-middle-drawer-of-the-cabinet,
    libero-goal.put-the-bowl-on-the-stove,
    libero-goal.put-the-wine-bottle-on-top-of-the-cabinet,
    libero-goal.open-the-top-drawer-and-put-the-bowl-inside,
    libero-goal.put-the-bowl-on-top-of-the-cabinet,
    libero-goal.push-the-plate-to-the-front-of-the-stove,
    libero-goal.put-the-cream-cheese-in-the-bowl,
    libero-goal.turn-on-the-stove,
    libero-goal.put-the-bowl-on-the-plate,
    libero-goal.put-the-wine-bottle-on-the-rack
  pretrain_tasks: ""   # recorded too, for runs with `--pretrain-tasks` in their options; "" none
  # Scripted-expert demos from the last fixed initial states (40-49); evaluation episode i
  # starts from state i, so evaluation never starts where a demo did.
  demos_per_task: 10
  image_size: 64
  cameras: agentview       # one camera: 1.6x the speed of two in LIBERO's scene
  format: hdf5             # LIBERO's own layout (the only one for LIBERO tasks)
  seed: 0                  # not used for LIBERO: the initial states decide the demos
  state: robot             # LIBERO observes the robot state only (no object state)

annotate:
  workers: 2
  state: robot
  skill_names: object

train:
  threads: null         # the cores idle when training starts (train/cores.py)
  data:
    chunk: 8
    replay_per_task: 5     # the paper's protocol
    heldout_per_task: 1
    augment_shift: 0
  model:
    hidden: 64
    layers: 2
    heads: 4
    vision_channels: 16
    adapter_dim: 16
    transition_experts: 4
  optim:
    steps_per_stage: 3000  # ~1.8 min per stage here; evaluation is the cost (see above)
    batch_size: 64
    lr: 0.001
    warmup_steps: 100
    skill_weight: 0.1
    trainable: all        # every method trains every parameter at every stage (docs/TRAINING.md)
    checkpoint_every: 250

evaluate:
  episodes: 2              # initial states 0 and 1 of each task; the paper uses 50
  final_episodes: 2        # the last stage (Final SR)
  workers: 2

# One seed each: a run takes ~30 min here (docs/results/history/libero-goal.md).
runs:
  sequential-s0: {method: sequential, seed: 0, options: ""}
  er-s0: {method: er, seed: 0, options: ""}
  sce-s0: {method: sce, seed: 0, options: ""}
