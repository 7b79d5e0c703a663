hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: /work/exp15/docs/results/learning/runs/walker_walk/wave9
    subdir: ${hydra.job.override_dirname}
  launcher:
    _target_: hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher
    n_jobs: 1
    backend: null
    prefer: processes
    require: null
    verbose: 0
    timeout: null
    pre_dispatch: 2*n_jobs
    batch_size: auto
    temp_folder: null
    max_nbytes: null
    mmap_mode: r
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params: null
  help:
    app_name: ${hydra.job.name}
    header: '${hydra.help.app_name} is powered by Hydra.

      '
    footer: 'Powered by Hydra (https://hydra.cc)

      Use --hydra-help to view Hydra specific help

      '
    template: '${hydra.help.header}

      == Configuration groups ==

      Compose your configuration from those groups (group=option)


      $APP_CONFIG_GROUPS


      == Config ==

      Override anything in the config (foo.bar=value)


      $CONFIG


      ${hydra.help.footer}

      '
  hydra_help:
    template: 'Hydra (${hydra.runtime.version})

      See https://hydra.cc for more info.


      == Flags ==

      $FLAGS_HELP


      == Configuration groups ==

      Compose your configuration from those groups (For example, append hydra/job_logging=disabled
      to command line)


      $HYDRA_CONFIG_GROUPS


      Use ''--cfg hydra'' to Show the Hydra config.

      '
    hydra_help: ???
  hydra_logging:
    version: 1
    root: null
    disable_existing_loggers: false
  job_logging:
    version: 1
    root: null
    disable_existing_loggers: false
  env: {}
  mode: null
  searchpath: []
  callbacks: {}
  output_subdir: .hydra
  overrides:
    hydra:
    - hydra.sweep.dir=/work/exp15/docs/results/learning/runs/walker_walk/wave9
    - hydra.sweep.subdir=${hydra.job.override_dirname}
    - hydra.job.config.override_dirname.exclude_keys=[task,task_defaults,arm,steps,registry,jobs,threads,rollouts.eval]
    - hydra.job.config.override_dirname.item_sep=__
    - hydra.launcher.n_jobs=1
    task:
    - +task_defaults=walker
    - task=walker_walk
    - arm=scratch
    - seed=2
    - steps=20000
    - jobs=1
    - threads=1
    - rollouts.eval=false
    - registry=/work/exp15/runs/learning-registry
    - agent.hidden=[256,256]
  job:
    name: compare_job
    chdir: false
    override_dirname: agent.hidden=[256,256]__seed=2
    id: ???
    num: ???
    config_name: compare_job
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: __
        exclude_keys:
        - task
        - task_defaults
        - arm
        - steps
        - registry
        - jobs
        - threads
        - rollouts.eval
  runtime:
    version: 1.3.8
    version_base: '1.1'
    cwd: /work/exp15
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: /work/exp15/conf
      schema: file
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: ???
    choices:
      task_defaults: walker
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: none
      hydra/hydra_logging: none
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: joblib
      hydra/output: default
  verbose: false
task: walker_walk
seed: 2
steps: 20000
registry: /work/exp15/runs/learning-registry
device: cpu
threads: 1
train:
  min_replay: 1000
  updates_per_step: 1
  replay_size: 1000000
  log_interval: 1000
  save_interval: 0
  save_replay: true
eval:
  interval: 5000
  episodes: 5
  deterministic: true
rollouts:
  eval: false
  train_every: 0
  render: false
tensorboard: false
agent:
  impl: auto
  hidden:
  - 256
  - 256
  q_lr: 0.001
  sampler_lr: 0.0001
  gamma: 0.99
  alpha: 1.0
  reward_scale: 100.0
  batch_size: 256
  value_particles: 16
  value_proposal: policy
  svgd_particles: 16
  kernel_update_ratio: 0.5
  target_update_interval: 1000
  tau: 0.005
  svgd_space: pretanh
  double_q: true
  anneal_updates: 0
  alpha_final: 0.001
  sampler_delay: 0
name: null
transfer: all
prefill_episodes: 0
q_recentre: false
arm: scratch
jobs: 1
