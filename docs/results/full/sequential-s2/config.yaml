method: sequential
seed: 2
device: auto
threads: 2
data:
  chunk: 8
  replay_per_task: 5
  heldout_per_task: 2
  image_size: null
  cameras: null
  augment_shift: 0
  cache_frames_mb: 2048
  workers: 0
model:
  hidden: 64
  layers: 2
  heads: 4
  vision_channels: 16
  language: learned
  language_path: null
  adapter_dim: 16
  transition_experts: 4
  flow_steps: 10
  execution_routing: hard
optim:
  steps_per_stage: 3000
  batch_size: 64
  lr: 0.001
  weight_decay: 0.0001
  warmup_steps: 100
  skill_weight: 0.1
  trainable: adapters
  grad_clip: 1.0
  checkpoint_every: 250
  log_every: 25
