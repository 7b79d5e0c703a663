# Soft Q-Learning: the authors' MuJoCo settings (../shared/design/sql-reference.md).
hidden: [128, 128]
q_lr: 3.0e-4
sampler_lr: 3.0e-4
gamma: 0.99
alpha: 1.0              # temperature of pi(a|s) ~ exp(Q(s, a) / alpha)
reward_scale: 30.0      # the authors' code has no alpha: reward_scale plays 1 / alpha.
                        # 30 suits dm_control's [0, 1] per-step rewards (tuned on cheetah, see
                        # task_defaults/cheetah.yaml); multigoal overrides it with 0.1
batch_size: 128
value_particles: 16     # K uniform samples for the soft value
svgd_particles: 16      # M sampler particles per state (fixed + updated)
kernel_update_ratio: 0.5
target_update_interval: 1000   # hard copy every N updates ...
tau: 0.0                # ... unless tau > 0: Polyak averaging every update
impl: auto              # reference (autograd, the spec) | fast (hand-written, CPU) | auto
svgd_space: action      # action: SVGD on the box | pretanh: in the pre-tanh space (Jacobian)
double_q: false         # clipped double Q: min of two Q networks in target and SVGD energy
anneal_updates: 0       # fine-tuning schedule: alpha -> alpha_final over N updates; 0 = off
alpha_final: 1.0e-3
