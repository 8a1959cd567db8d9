# Motion optimisation settings (hmp_ros.optim.config.OptimizationConfig).
#
# Total cost of the seed paper, c(delta, x) = sum_i lambda_i c_i:
#   human:  lambda_1 c_c + lambda_2 c_g + lambda_3 c_o
#   robot:  lambda_4 c_Rg + lambda_5 c_Ro + lambda_6 c_smooth
#   joint:  lambda_7 c_j
# Units: delta is added to the network's per-frame velocity (metres or
# radians per frame at 30 Hz) and acts on every later step, so a small delta
# moves the prediction a lot; goals are squared metres. The weights below
# were chosen on the constant-velocity rollout (hmp_ros.optim.rollouts):
# they reach goals to well under 1 cm, keep the key points out of the
# obstacle, and give a collision-free crossing with a small detour.
weights:
  control: 1000.0          # lambda_1: ||delta||^2, keeps the prediction near the network's
  goal: 1000.0             # lambda_2: ||key point at T - goal||^2 (hand or pelvis)
  obstacle: 1.0            # lambda_3: sum_t exp(-alpha SDF(p_t)) |p_t - p_{t-1}| over the 9 key points
  robot_goal: 1000.0       # lambda_4: ||robot frame at T - goal||^2
  robot_obstacle: 1.0      # lambda_5: as lambda_3 for the robot frame, SDF minus its body radius
  robot_smoothness: 1000.0 # lambda_6: (x - x_now)^T K (x - x_now) per robot coordinate (accelerations)
  human_robot: 1.0e+5      # lambda_7: c_j (form below); 0 turns the joint objective off
  # Not in the paper: with only K's accelerations a planned robot may loop or
  # jump at any speed. c_v = sum_t |x_t - x_{t-1}|^2 (kinetic energy per step)
  # makes a detour cost its length; c_s = sum max(0, |x_t - x_{t-1}| - v_max dt)^2
  # holds every coordinate to its URDF velocity limit (a soft constraint).
  robot_velocity: 1.0
  robot_speed: 1.0e+7

# Sharpness of the obstacle potential exp(-alpha SDF), 1/m: at 5 cm from a
# surface the potential is exp(-1). Keep alpha * (deepest penetration) below
# ~80: exp overflows float32 near 88 and the guard then falls back.
alpha: 20.0

# Robot smoothness matrix K: 'paper' is K exactly as printed in the seed
# (banded 6, -4, 1 with a last diagonal entry of 1); it is indefinite (min
# eigenvalue ~ -1.42), so x^T K x is unbounded below on its own. 'free_end'
# is the sum of squared accelerations D^T D (positive semi-definite; it
# differs from the printed K only in its last two rows). Both are applied to
# x - x_now, i.e. the robot starts at rest where it is.
smoothness: free_end

# Metres from any human key point to the robot body surface below which a
# crossing counts as a collision (plan_crossing's "collision").
safety_distance: 0.2

human_robot:
  # 'paper': sum_t exp(-alpha |p_t - x_t|) Delta_H Delta_R, the seed's term.
  #   With the product of arc lengths a standing agent costs nothing however
  #   close, and the optimiser lowers it by slowing an agent or by large
  #   detours; on the crossing it either still collides (moderate lambda_7)
  #   or sends the human on a loop of metres (large lambda_7).
  # 'margin': sum_t max(0, m - |p_t - x_t|)^2 with m = robot radius +
  #   safety_distance + buffer: zero when clear, whatever the speeds. The
  #   crossing experiment uses this one.
  form: margin
  alpha: 5.0      # 1/m, for the 'paper' form
  planar: true    # distances in x-y (a mobile base beside a walking human)
  buffer: 0.15    # m beyond safety_distance where the 'margin' form starts
  # 'rigid': c_j sees the person's body of the network's own prediction,
  # carried along by the base of the optimised one (a function of delta
  # through the base translation only: the person steps aside as a whole).
  # 'full': every key point of the optimised prediction.
  human_points: rigid
  # The person's share of c_j in the joint solve (the robot's plan always sees
  # all of it). 0: the robot yields, the person is predicted as the network and
  # their own goals say. 1: the person is pushed by c_j too (block-coordinate
  # descent on the whole c_H + c_R + c_j).
  human_share: 0.0

solver:
  # 'gauss_newton' (Levenberg-Marquardt on the squared residuals, the default:
  # converges in a few rollouts, see hmp_ros/optim/gauss_newton.py) or 'lbfgs'
  # (the reference). Joint human-robot problems are solved by blocks: the
  # robot's trajectory with the human held, then the human with the robot held.
  method: gauss_newton
  max_iterations: 100       # L-BFGS iterations / Gauss-Newton linearisations
  max_evaluations: null     # cost+gradient evaluations (each one rollout); null = 2.5 x iterations
  wall_time: null           # seconds per solve; null = unlimited (set it in the online node)
  history_size: 20          # L-BFGS memory
  line_search: strong_wolfe # or null for fixed steps of lr
  lr: 1.0
  tolerance_grad: 1.0e-7
  tolerance_change: 1.0e-9
  damping: 1.0e-3           # Gauss-Newton: initial Levenberg-Marquardt damping (relative)
  tolerance_cost: 1.0e-4    # Gauss-Newton: stop when a step lowers the cost by less than this share
  delta_knots: 0            # Gauss-Newton: 0 = delta per step; K >= 2 = K knots, interpolated
  delta_channels: all       # Gauss-Newton: 'all' or 'base_xy' (the base's x, y only)
  max_robot_step: 0.2       # Gauss-Newton: m (rad) a robot coordinate may move per step; null = no limit
  joint_rounds: 3           # Gauss-Newton: robot/human block rounds of a joint solve
  # Gauss-Newton, goal-only problems (control + goal): after each linearisation,
  # up to this many further steps on the goal rows corrected along each step
  # taken (Broyden). One rollout each, no backward pass; 0 = off.
  secant_steps: 2
  # Gauss-Newton, goal-only problems, online: up to this many consecutive cycles
  # start from the goal rows the previous cycle ended with (one rollout, no
  # backward pass) before one linearises again (the exact gradient keeps the
  # iteration on the true optimum); a carried step that does not lower the
  # cost also linearises. 0 = every cycle linearises.
  carried_cycles: 10
  # Online: how the previous cycle's delta and goal rows seed the next (WarmStart).
  # 'lag': delta's step t, and its block of the goal rows, from the old step with
  # as many steps to the horizon's end: the goal at the end is reached through the
  # steps between, in either cycle. 'time': from the old step t + shift, the
  # same moment, shifted as a plan in time (the robot's trajectory always is).
  # Side by side on the bench's 12 reaching clips at 30 Hz
  # (docs/results/bench/warm_start_alignment): goal error median 23.2 -> 16.4 mm,
  # cost_ratio 4.85 -> 3.81, the same cycle time.
  warm_start_alignment: lag
  # Gauss-Newton, goal-only problems, online: take the carried step's trials from
  # where the previous solution's goal point is expected, in the same rollout that
  # evaluates the start point (one pass less a cycle). Off: the expectation is off
  # by as much as the residual near convergence (bench clips: cycles 9 ms faster at
  # the median, goal error 2.6 x as large).
  speculative_step: false
  # Gauss-Newton, goal-only problems, online: correct the carried goal rows in the
  # rollout that evaluates the start point, by probes along the rows times each of
  # this many time profiles (t/T)^p and along delta (3 x profiles + 1 more batch
  # rows): the rows are then exact on that span. The network's sensitivity moves
  # between cycles mostly in how it spreads over the horizon, which the profiles
  # follow. Side by side on the bench's 12 reaching clips at 10 Hz (50 ms a solve,
  # docs/results/bench/carried_probes): cost_ratio 3.42 -> 2.68, goal error p90
  # 42 -> 19 mm, in the same cycle time; at 30 Hz (25 ms) they add 5-8 ms a cycle,
  # so they are used only where wall_time is at least carried_probes_min_budget
  # and below exact_min_budget (or unset). 0 = off.
  carried_probes: 3
  carried_probes_min_budget: 0.04   # s
  # Gauss-Newton, goal-only problems, online: a solve with a wall_time of at least
  # this linearises exactly every cycle and carries no rows (nor probes). An exact
  # linearisation and its trial batch take about 40 ms on the reference 2-core CPU;
  # where they fit, the exact step converges further in the same cycle time. Side by
  # side on the bench's 12 reaching clips (docs/results/bench/exact_min_budget):
  # at 10 Hz with 50 ms a solve (predictor_node's defaults) cost_ratio median 3.03
  # -> 1.43 (the goal error's p90 34 against 13 mm: one exact step, no secant step
  # after it), at 5 Hz with 100 ms 1.31 -> 1.15. null = always carry.
  exact_min_budget: 0.045   # s
  # Gauss-Newton, goal-only problems, online: a person's first goal cycle (no warm
  # start, so no rows to carry) needs an exact linearisation and a trial, about
  # 1.4 linearisations (31 ms here). 'solve': make them in the cycle, whatever the
  # budget; 'defer': publish the network's own prediction (optimised false,
  # solver_status 'deferred') and take that first iteration after publication, in
  # the preparation phase, so that the next cycle goes on from it as 'solve''s
  # second cycle would; 'auto': defer when wall_time is set and 1.4 x the last
  # measured linearisation (30 ms until one is) would overrun it. Side by side on
  # the bench's 12 reaching clips at 30 Hz, 25 ms a solve
  # (docs/results/bench/cold_start_first_cycle, 2026-12-18):
  #   cold_start                    cycle p50 / p95   goal error median
  #   solve (05:07)                 29.6 / 47.3 ms    14.0 mm
  #   auto, preparation linearises  29.7 / 33.0 ms    15.1 mm
  #   solve (05:34)                 30.6 / 34.7 ms    14.0 mm
  #   auto, preparation steps       30.5 / 33.8 ms    14.2 mm
  # Each clip's first cycle is the only one that linearises (4 % of the cycles)
  # and, with 'solve', sets the p95 when the machine is otherwise quick; the
  # bench runs a preparation phase after every cycle, outside the cycle's time.
  # The node does not: at rate_hz 30 its tick has no room for one after a
  # deferred cycle, so the next cycle linearises in the cycle instead, a frame
  # later, and the deferral gains the node nothing. The goal probe into
  # predictor_node at 30 Hz (median distance to the goal, 2026-12-18): 'solve'
  # 1.7, 1.5, 1.9 cm; 'auto' 1.6, 1.7 cm (preparation linearising only), then
  # 2.3, 2.4, 1.5 cm (preparation stepping, as 'auto' now does; 3 deferred
  # cycles in the last run, one a clip): within the probe's own spread. The
  # bench's gain is work moved out of the timed cycle: 'solve'. 'auto' is for
  # set-ups whose ticks hold a preparation phase.
  cold_start: solve
  # Gauss-Newton, goal-only problems, online: the trial after a carried start
  # point (the previous solution evaluated on this cycle's data) is taken
  # whatever the clock says ('always'), or skipped when the pass just measured
  # says it would overrun wall_time ('within_budget'; the cycle then publishes
  # that start point and keeps its rows). 'within_budget' holds the budget
  # strictly (bench clips as above: p95 31.1 against 33.0 ms, goal error 15.7
  # against 15.1 mm), but at predictor_node's 30 Hz the start point and its trial
  # do not fit the node's solve budget and the probe's median went from 1.7 to
  # 7.7 cm (4.1 cm with 25 ms a solve): 'always'.
  carried_first_trial: always
  # Gauss-Newton, batched rollouts: candidates in each trial batch. 5: the damped
  # step, its half and quarter, and the step damped 1e3 and 1e6 times more; 3: the
  # step, its half, and the step damped 1e3 times more; 1: the damped step alone.
  # Each is a batch row, and with the native rollout (hmp_ros/model/native) a row
  # costs its share of the pass. By the work a cycle does (machine-independent,
  # docs/results/bench/convergence/trial_steps_2026-12-18): cost_ratio 2.31
  # against 2.95 with carried rows, 1.58 against 1.71 with an exact step a cycle;
  # side by side at 30 Hz, 25 ms a solve (docs/results/bench/native_rollout):
  # cycles p50 59.4 against 68.9 ms on a 2-core AMD EPYC VM, cost_ratio 3.26
  # against 3.23. But from a cold start 5 converge further per iteration (a walking
  # wrist goal, 3 iterations: 3 % of the initial cost left against 6 %), and the
  # paper's experiments were run with 5, so 5 stays the default.
  trial_steps: 5
  # The same for a model of carried goal rows (solver.carried_cycles): its step and
  # secant steps. A carried cycle starts from the last solution, where the cold
  # start's case for 5 does not hold; 3 converges further per cycle there
  # (cost_ratio 2.31 against 2.95, above) in a pass of 3 rows instead of 5.
  carried_trial_steps: 3
  # Gauss-Newton: the robot's solve with the person held (a plan's robot block) by
  # numpy residuals and their Jacobians (hmp_ros/optim/robot_block.py), each trial
  # at three dampings; false: through the problem's torch evaluation and autograd,
  # one damping a trial (the reference path). Side by side on the bench's crossing
  # (docs/results/bench/robot_block): see the README, "Real time".
  robot_block: true

# How delta passes the network's velocity skip (hmp_ros/model/network.py):
# 'acceleration' (the paper's "additional acceleration term": delta_k repeats
# in every later velocity; goals are reached within a cycle or two) or
# 'velocity' (a one-step velocity change the network reacts to: bends the
# rest of the body less, but needs many more solver steps; README, reaching).
delta_mode: acceleration

# c_c's weight on delta's base-position channels (the pelvis x, y, z),
# relative to the joints' and the base rotation's, for a goal on any key point
# but the pelvis (a goal on the pelvis, as in walking, obstacles and crossing,
# always has 1: the base has to carry it). 1 = the paper's plain ||delta||^2.
# With 1, a hand goal is cheapest reached by carrying the whole body toward
# it, which moves every key point away from where the person goes: on the
# 114 test-split reaching windows the goal-informed body error at 1 s is
# 1.09 x the network's, 0.81 x with 1000 (32 windows: 0.80 with 100, 0.78
# with 10000; held-out styles: no difference, mean 0.99 x with 1, 100, 1000).
# But a weighted base leaves the goal to the joints, through the network, and
# the online solver no longer converges within a cycle: the goal probe's
# median wrist error 1.8 cm with 1, 4.3 cm with 100, 4.8 cm with 1000 (target
# 3 cm); hmp bench goal error 0.5 cm -> 1.9 cm, p95 35.7 -> 46.6 ms (README,
# reaching). So the default stays the paper's; 1000 is for offline use.
base_position_control: 1.0

# For a hand goal of a person standing (the gates below), where the states off
# the goal's limb come from: 'network', the network's own prediction
# (delta = 0), blended by the gates' share; 'optimised', the rollout with delta
# everywhere (the paper). Not in the paper: delta is an input of the network,
# which reacts to the arm it is fed, and for a person standing that reaction is
# mostly error (the pelvis and knees drift, the other hand follows the raised
# one). With 'network' the goal informs the limb alone; the limb's states still
# come from the network with delta as its input (hmp_ros/optim/off_limb.py).
off_limb_states: network
# With off_limb_states 'network', under the same gates: the base and the legs
# held where the network's first frame puts them for the whole horizon
# ('held'), or from the network's prediction ('network'). Not in the paper: a
# hand goal within reach needs no step, and for people it never saw the
# network moves a standing person's legs (masculine raises: ankles 5-10 cm
# off at 1 s, where zero velocity is 0-0.2 cm off). Picked on the
# leave-one-style-out folds (docs/results/loso/limb/lower_body_held), with the
# goal-informed / network body error at 1 s:
#   standing_lower_body  active elderly exhausted feminine masculine normal  mean
#   network               0.658  0.547   0.515    0.682    0.809   0.611  0.637
#   held                  0.417  0.400   0.374    0.423    0.546   0.323  0.414
standing_lower_body: held

# c_c's weight on delta's channels off the goal key point's limb (for a wrist:
# the elbow, shoulder and inner shoulder, hmp_ros.skeleton.limb_of), relative
# to the limb's, for a person standing; never for a goal on the pelvis. 1 is
# the paper's plain ||delta||^2.
# Both were picked on the leave-one-style-out folds' reaching windows (64 a
# fold, docs/results/loso/limb): goal-informed / network body error at 1 s,
# mean of the six held-out styles:
#   off_limb_control      1      10     100    1000   10000
#   states 'optimised'  1.150     -    0.779  0.727  0.741
#   states 'network'    0.637  0.658  0.675  0.686  0.710
# With 'optimised' the weight keeps the torso and base from carrying the hand
# (with 1 that moved every other key point away from where the person goes);
# with 'network' they cannot move the prediction off the limb anyway, and the
# paper's term reaches the goal closest (wrist 0.5-2.9 cm from it, against
# 2.5-11 cm with 1000).
off_limb_control: 1.0
# Both apply only where the limb can do the reaching: a person standing (the
# base's x-y travel over the observed second at most standing_travel metres;
# none from moving_travel) and a goal within arm's reach (its x-y distance from
# the base now at most within_reach; none from beyond_reach), linearly in the
# share between (off_limb_control ** share). A walking person, or one about to
# walk to a goal, carries it with the whole body: on the training split's
# reaching windows the travel is at most 0.04 m and the goal at most 0.50 m
# from the base, on its walking windows (wrist 1 s ahead) 99 % travel at least
# 0.5 m and have the goal at least 0.52 m away. Without these gates the goal
# probe's walks (each starting from standing) missed the goal by a median
# 5.4 cm with off_limb_control 1000.
standing_travel: 0.1
moving_travel: 0.3
within_reach: 0.5
beyond_reach: 0.7

# Steps the previous cycle's solution is shifted by to warm-start the next
# (one prediction cycle per frame).
warm_start_shift: 1
