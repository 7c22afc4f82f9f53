# record -> annotate -> train (one per entry of `runs`: method, seed) -> evaluate -> report;
# every parameter is in params.yaml. Outputs live under data/ (git-ignored, DVC-cached; no
# remote is needed).
stages:
  record:
    cmd: >-
      sce-sim record --tasks "${record.tasks},${record.pretrain_tasks}"
      --demos-per-task ${record.demos_per_task}
      --image-size ${record.image_size} --cameras ${record.cameras} --format ${record.format}
      --seed ${record.seed} --state ${record.state} --out data/demos --work-dir data/work
    params: [record]
    outs: [data/demos]

  annotate:
    cmd: >-
      sce-annotate data/demos --out data/shards --workers ${annotate.workers}
      --state ${annotate.state} --skill-names ${annotate.skill_names} --quiet
    deps: [data/demos]
    params: [annotate]
    outs: [data/shards]

  # One train and one evaluate stage per entry of `runs` (params.yaml): train@<name>,
  # evaluate@<name>, the run folder data/runs/<name>; an entry's `options` are extra sce-train
  # flags for that run alone (e.g. "--set model.train_routing=schedule"; "" for none). DVC
  # deletes a stage's outputs before it reruns it; a recording, a run or an evaluation in
  # progress lives in data/work/, so a killed `dvc repro` continues it (from the demos recorded,
  # the last checkpoint, the episodes run) instead of starting it again.
  train:
    foreach: ${runs}
    do:
      cmd: >-
        sce-train --shards data/shards --tasks "${record.tasks}" --method ${item.method}
        --seed ${item.seed} --config params.yaml --config-section train
        --out data/runs/${key} --work-dir data/work --quiet ${item.options}
      deps: [data/shards]
      params: [train, record.tasks]
      outs:
        - data/runs/${key}/checkpoints
        - data/runs/${key}/offline
        - data/runs/${key}/normalizer
        - data/runs/${key}/tb
        - data/runs/${key}/config.yaml
        - data/runs/${key}/stages.json
        - data/runs/${key}/skillbase.json

  evaluate:
    foreach: ${runs}
    do:
      cmd: >-
        sce-eval data/runs/${key} --episodes ${evaluate.episodes}
        --final-episodes ${evaluate.final_episodes} --workers ${evaluate.workers}
        --work-dir data/work
      deps:
        - data/runs/${key}/checkpoints
        - data/runs/${key}/stages.json
      params: [evaluate]
      outs:
        - data/runs/${key}/eval
      plots:
        - data/runs/${key}/plots
      metrics:
        - data/runs/${key}/metrics.json

  report:
    cmd: sce-report data/runs/* --out data/report/results.md
    deps: [data/runs]
    outs: [data/report]
