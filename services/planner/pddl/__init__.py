"""PDDL and PDDLStream: the model, parsing and checks (with file and line in every error), matching, and
writing back."""

from services.planner.pddl.checks import check_problem
from services.planner.pddl.model import Action, Axiom, Domain, PddlWarning, Predicate, Problem, Stream
from services.planner.pddl.reader import parse_domain, parse_problem, parse_stream_file, parse_streams
from services.planner.pddl.sexpr import PddlSyntaxError

__all__ = [
    "Action",
    "Axiom",
    "Domain",
    "PddlSyntaxError",
    "PddlWarning",
    "Predicate",
    "Problem",
    "Stream",
    "check_problem",
    "parse_domain",
    "parse_problem",
    "parse_stream_file",
    "parse_streams",
]
