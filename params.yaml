# The embedded default profile: the README's main job (`make demo` = `dvc repro`), sized to
# finish within 30 minutes on 2 CPU cores from a fresh machine. The full profile is
# params-full.yaml (docs/RESULTS.md). `dvc exp run -S train.optim.steps_per_stage=800`
# sweeps a value; `dvc params diff` shows what changed.

record:
  # Three tasks the policy learns to >= 60 % right after their stage when it sees the objects'
  # poses, so that forgetting can show (docs/RESULTS.md). Door second: right after lift it
  # was learned 19/20 (20 episodes, one run), after the can 3/10 to 7/10 (docs/RESULTS.md).
  tasks: lift,door,pick-place-can    # recorded, and learned one stage per task in this order
  pretrain_tasks: ""   # recorded too, for runs with `--pretrain-tasks` in their options; "" none
  demos_per_task: 15
  image_size: 64                     # 64 px trains ~2x faster than 84 px on the CPU
  cameras: agentview,eye_in_hand
  format: hdf5
  seed: 0
  state: robot+objects               # the robot state and the objects' poses (or robot)

annotate:
  workers: 1
  state: robot+objects               # observation.state: robot+objects, or robot
  skill_names: object                # or action: skills named "grasp", not "grasp the can"

# A TrainConfig (train/config.py), read by `sce-train --config params.yaml --config-section train`;
# method and seed come from the matrix below.
train:
  threads: null         # the cores idle when training starts (train/cores.py)
  data:
    chunk: 8
    replay_per_task: 5
    heldout_per_task: 1
    augment_shift: 0      # random shift in px; 0 measured best here (docs/TRAINING.md)
    # The states' std is fit once, on lift; quaternions, gripper and joints get at least this
    # std, so that door's wrist turn does not reach the network at 72 std (docs/TRAINING.md).
    bounded_min_std: 0.25
  model:
    hidden: 64
    layers: 2
    heads: 4
    vision_channels: 16
    adapter_dim: 16
    transition_experts: 4
  optim:
    steps_per_stage: 2000
    batch_size: 32
    lr: 0.001
    warmup_steps: 50
    skill_weight: 0.1
    trainable: all        # every method trains every parameter at every stage (docs/TRAINING.md)
    checkpoint_every: 200

evaluate:
  episodes: 5         # per task and stage; the paper uses 50 (docs/EVALUATION.md, "Episodes")
  final_episodes: 10  # per task at the last stage: it alone decides Final SR
  workers: 2

# One training run per entry, named <method>-s<seed> by convention: the stages train@<name>
# and evaluate@<name>, the folder data/runs/<name>. `sce-report` makes one row of the runs
# whose names differ only in -s<seed>, averaged over their seeds.
runs:
  sequential-s0: {method: sequential, seed: 0, options: ""}
  er-s0: {method: er, seed: 0, options: ""}
  sce-s0: {method: sce, seed: 0, options: ""}
