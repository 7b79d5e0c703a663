hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: /work/exp15/runs/quadruped_goal_umaze/T_s4/runs
    subdir: ${hydra.job.num}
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
    - hydra.sweep.dir=/work/exp15/runs/quadruped_goal_umaze/T_s4/runs
    - hydra.launcher.n_jobs=1
    task:
    - +task_defaults=quadruped
    - task=quadruped_goal_umaze
    - steps=50000
    - eval.interval=5000
    - eval.episodes=5
    - eval.deterministic=False
    - threads=1
    - rollouts.eval=False
    - agent.double_q=True
    - agent.svgd_space=pretanh
    - agent.tau=0.005
    - agent.reward_scale=300
    - registry=runs/transfer-registry
    - seed=4
    - arm='quadruped-run-any@v1'
    - jobs=1
  job:
    name: compare_job
    chdir: false
    override_dirname: +task_defaults=quadruped,agent.double_q=True,agent.reward_scale=300,agent.svgd_space=pretanh,agent.tau=0.005,arm='quadruped-run-any@v1',eval.deterministic=False,eval.episodes=5,eval.interval=5000,jobs=1,registry=runs/transfer-registry,rollouts.eval=False,seed=4,steps=50000,task=quadruped_goal_umaze,threads=1
    id: compare_job_0
    num: 0
    config_name: compare_job
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys: []
  runtime:
    version: 1.3.8
    version_base: '1.3'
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
    output_dir: /work/exp15/runs/quadruped_goal_umaze/T_s4/runs/0
    choices:
      task_defaults: quadruped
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
