# The embedded default profile: the README's main job (`make demo` = `dvc repro`), sized to
# finish within 30 minutes on 2 CPU cores from a fresh machine. The full profile is
# params-full.yaml (docs/RESULTS.md). `dvc exp run -S train.optim.steps_per_stage=800`
# sweeps a value; `dvc params diff` shows what changed.

record:
  tasks: lift,stack,pick-place-can   # recorded, and learned one stage per task in this order
  pretrain_tasks: ""   # recorded too, for runs with `--pretrain-tasks` in their options; "" none
  demos_per_task: 10
  image_size: 64                     # 64 px trains ~2x faster than 84 px on the CPU
  cameras: agentview,eye_in_hand
  format: hdf5
  seed: 0
  state: robot                       # or robot+objects: the objects' poses too (hdf5)

annotate:
  workers: 1
  state: robot                       # observation.state: robot, or robot+objects
  skill_names: object                # or action: skills named "grasp", not "grasp the can"

# A TrainConfig (train/config.py), read by `sce-train --config params.yaml --config-section train`;
# method and seed come from the matrix below.
train:
  threads: 2
  data:
    chunk: 8
    replay_per_task: 5
    heldout_per_task: 1
    augment_shift: 0      # random shift in px; 0 measured best here (docs/TRAINING.md)
  model:
    hidden: 64
    layers: 2
    heads: 4
    vision_channels: 16
    adapter_dim: 16
    transition_experts: 4
  optim:
    steps_per_stage: 1500
    batch_size: 32
    lr: 0.001
    warmup_steps: 50
    skill_weight: 0.1
    trainable: all        # every method trains every parameter at every stage (docs/TRAINING.md)
    checkpoint_every: 200

evaluate:
  episodes: 10        # per task and stage; the paper uses 50 (docs/EVALUATION.md, "Episodes")
  final_episodes: 20  # per task at the last stage: it alone decides Final SR
  workers: 2

# One training run per entry, named <method>-s<seed> by convention: the stages train@<name>
# and evaluate@<name>, the folder data/runs/<name>. `sce-report` averages runs of a method
# over their seeds.
runs:
  sequential-s0: {method: sequential, seed: 0, options: ""}
  er-s0: {method: er, seed: 0, options: ""}
  sce-s0: {method: sce, seed: 0, options: ""}
