# record -> annotate -> train (methods x seeds) -> evaluate -> report; every parameter is in
# params.yaml. Outputs live under data/ (git-ignored, DVC-cached; no remote is needed).
stages:
  record:
    cmd: >-
      sce-sim record --tasks ${record.tasks} --demos-per-task ${record.demos_per_task}
      --image-size ${record.image_size} --cameras ${record.cameras} --format ${record.format}
      --seed ${record.seed} --out data/demos
    params: [record]
    outs: [data/demos]

  annotate:
    cmd: sce-annotate data/demos --out data/shards --workers ${annotate.workers} --quiet
    deps: [data/demos]
    params: [annotate]
    outs: [data/shards]

  train:
    matrix:
      method: ${methods}
      seed: ${seeds}
    cmd: >-
      sce-train --shards data/shards --tasks ${record.tasks} --method ${item.method}
      --seed ${item.seed} --config params.yaml --config-section train
      --out data/runs/${item.method}-s${item.seed} --quiet
    deps: [data/shards]
    params: [train, record.tasks]
    outs:
      - data/runs/${item.method}-s${item.seed}/checkpoints
      - data/runs/${item.method}-s${item.seed}/offline
      - data/runs/${item.method}-s${item.seed}/tb
      - data/runs/${item.method}-s${item.seed}/config.yaml
      - data/runs/${item.method}-s${item.seed}/stages.json
      - data/runs/${item.method}-s${item.seed}/skillbase.json

  evaluate:
    matrix:
      method: ${methods}
      seed: ${seeds}
    cmd: >-
      sce-eval data/runs/${item.method}-s${item.seed} --episodes ${evaluate.episodes}
      --workers ${evaluate.workers}
    deps:
      - data/runs/${item.method}-s${item.seed}/checkpoints
      - data/runs/${item.method}-s${item.seed}/stages.json
    params: [evaluate]
    outs:
      - data/runs/${item.method}-s${item.seed}/eval
    plots:
      - data/runs/${item.method}-s${item.seed}/plots
    metrics:
      - data/runs/${item.method}-s${item.seed}/metrics.json

  report:
    cmd: sce-report data/runs/*-s* --out data/report/results.md
    deps: [data/runs]
    outs: [data/report]
