"""PDDL and PDDLStream: parsing (with file and line in every error), matching, and writing back."""

from services.planner.pddl.model import (
    Action,
    Axiom,
    Domain,
    PddlWarning,
    Predicate,
    Problem,
    Stream,
    check_problem,
    parse_domain,
    parse_problem,
    parse_streams,
)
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
    "parse_streams",
]
