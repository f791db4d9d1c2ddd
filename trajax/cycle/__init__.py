"""Work cycles: K rest-to-rest moves through waypoints, with dwells (a pick -> lift -> place -> return cycle).

Each move k is a joint path q_k(s) (``trajax.joint_path``) run with its own time profile from rest to rest
(thesis eq. 2.28 per move: sigma(0) = 0, sigma(1) = 1, sigma' = sigma'' = 0 at both ends), so the moves'
dynamics are independent and every cycle quantity separates over the moves:

  cycle energy  E = sum_k E_k(m_k, t_k)            (thesis eq. 5.2 per move; a dwell costs nothing under it),
  cycle time    T_cycle = sum_k t_k + sum_k dwell_k,
  feasibility   every move feasible (torque and speed ratios <= 1, thesis eq. 5.7).

A move may itself run through waypoints without stopping (``trajax.waypoints``: one joint path, one
profile); blending one move into the next is out of scope: it would couple the moves' dynamics.

The modules, each one job (their names are re-exported here):

* ``meeting``: consecutive moves meet in the same pose and joint configuration (``check_meeting``); a line
  move continues from where the previous one ended (``continue_line``).
* ``dwells``: the drives holding the arm at rest (``holding``, ``dwell_energy``).
* ``stacked``: the moves' tables stacked [K, ...], one batched call for a population x K moves
  (``CycleEvaluator``, ``make_cycle_evaluator``).
* ``min_time``: the minimum cycle time, min T = sum_k min_m tf_min_k(m) + dwells (``min_cycle_time_exact``,
  ``min_cycle_time_ga``).
* ``split``: the least energy at a motion time T, the split of T between the moves: tables and a min-plus
  convolution, the continuous polish and its KKT condition (``exact_cycle_energy``, ``energy_curve``).
* ``ga``: the thesis's binary GA over the whole cycle's genome (``ga_cycle_energy``).

Units: m, rad, s, J. Joint indices 1-based.
"""

from trajax.cycle.dwells import Holding, dwell_energy, holding
from trajax.cycle.ga import (CYCLE_ELITES, GENE_BITS, CycleGAResult, cycle_ga_config, decode_genes,
                             ga_cycle_energy, init_state, split_of_genes)
from trajax.cycle.meeting import (ALL_BRANCHES, MEET_POSE_TOL, MEET_Q_TOL, Meeting, check_meeting, continue_line,
                                  line_from, path_end_configurations, pose_gap, pose_of, wrapped)
from trajax.cycle.min_time import CycleTime, MoveTime, min_cycle_time_exact, min_cycle_time_ga
from trajax.cycle.split import (BOUND_RTOL, BRACKET_RTOL, FRONTIER_RTOL, MARGINAL_RTOL, POLISH_BATCH, Branches,
                                CycleEnergy, EnergyCurve, EnergyTables, Floors, GridSplit, Marginals, Profiles, Split,
                                cycle_energy_tables, energy_curve, evaluate_split, exact_cycle_energy, marginals,
                                min_plus_split, move_branches, move_floors, move_profiles, polish_split)
from trajax.cycle.stacked import CycleEvaluator, cycle_summary, make_cycle_evaluator, stack_tables

__all__ = [
    # meeting
    "ALL_BRANCHES", "MEET_POSE_TOL", "MEET_Q_TOL", "Meeting", "check_meeting", "continue_line", "line_from",
    "path_end_configurations", "pose_gap", "pose_of", "wrapped",
    # dwells
    "Holding", "dwell_energy", "holding",
    # stacked
    "CycleEvaluator", "cycle_summary", "make_cycle_evaluator", "stack_tables",
    # min_time
    "CycleTime", "MoveTime", "min_cycle_time_exact", "min_cycle_time_ga",
    # split
    "BOUND_RTOL", "BRACKET_RTOL", "FRONTIER_RTOL", "MARGINAL_RTOL", "POLISH_BATCH", "Branches", "CycleEnergy",
    "EnergyCurve", "EnergyTables", "Floors", "GridSplit", "Marginals", "Profiles", "Split", "cycle_energy_tables",
    "energy_curve", "evaluate_split", "exact_cycle_energy", "marginals", "min_plus_split", "move_branches",
    "move_floors", "move_profiles", "polish_split",
    # ga
    "CYCLE_ELITES", "GENE_BITS", "CycleGAResult", "cycle_ga_config", "decode_genes", "ga_cycle_energy", "init_state",
    "split_of_genes",
]
