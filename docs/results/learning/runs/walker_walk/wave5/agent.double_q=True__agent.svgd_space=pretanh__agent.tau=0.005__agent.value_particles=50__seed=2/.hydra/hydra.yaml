hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: /work/exp15/docs/results/learning/runs/walker_walk/wave5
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
    - hydra.sweep.dir=/work/exp15/docs/results/learning/runs/walker_walk/wave5
    - hydra.sweep.subdir=${hydra.job.override_dirname}
    - hydra.job.config.override_dirname.exclude_keys=[task,task_defaults,arm,steps,registry,jobs,threads,rollouts.eval]
    - hydra.job.config.override_dirname.item_sep=__
    - hydra.launcher.n_jobs=1
    task:
    - +task_defaults=walker
    - task=walker_walk
    - arm=scratch
    - seed=2
    - steps=100000
    - jobs=1
    - threads=1
    - rollouts.eval=False
    - registry=/work/exp15/runs/learning-registry
    - agent.value_particles=50
    - agent.value_proposal=uniform
    - agent.q_lr=0.0003
    - agent.sampler_lr=0.0003
    - agent.batch_size=128
  job:
    name: compare_job
    chdir: false
    override_dirname: agent.batch_size=128__agent.q_lr=0.0003__agent.sampler_lr=0.0003__agent.value_particles=50__agent.value_proposal=uniform__seed=2
    id: compare_job_0
    num: 0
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
    output_dir: /work/exp15/docs/results/learning/runs/walker_walk/wave5/agent.batch_size=128__agent.q_lr=0.0003__agent.sampler_lr=0.0003__agent.value_particles=50__agent.value_proposal=uniform__seed=2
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
