"""The trajectory planner of section 4: build the problem of eqs. (5)-(9), then solve it."""

from dmc.planner.chain import plan
from dmc.planner.problem import Evaluation, Problem, build_problem
from dmc.planner.scenario import CASES, LIMITS, PAPER_SCENARIO, Scenario, check_scenario
from dmc.planner.solve import PlanResult, Progress, SolverReport, WarmStart, solve

__all__ = [
    "CASES",
    "LIMITS",
    "PAPER_SCENARIO",
    "Evaluation",
    "PlanResult",
    "Problem",
    "Progress",
    "Scenario",
    "SolverReport",
    "WarmStart",
    "build_problem",
    "check_scenario",
    "plan",
    "solve",
]
