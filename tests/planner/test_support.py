"""Pure pieces of the PDDLStream semantics: what a formula relies on in a state, the certainty rewrite of
goals, and the domain rewrites the planners see (self-moves, universal conditions)."""

from __future__ import annotations

from services.planner.pddl.certainty import Certainty, uncertain_predicates
from services.planner.pddl.ground import FactIndex
from services.planner.pddl.reader import parse_domain, parse_streams
from services.planner.pddl.rewrite import compile_universals, forbid_self_moves
from services.planner.skeletons.support import Support, normalize

DOMAIN = """(define (domain d)
  (:requirements :strips :negative-preconditions :derived-predicates)
  (:predicates (At ?o ?p) (Free ?t ?o ?p) (Ok ?p) (Busy ?t) (Near ?p))
  (:derived (Busy ?t) (exists (?o ?p) (and (At ?o ?p) (not (Free ?t ?o ?p)))))
  (:derived (Near ?p) (exists (?o) (and (At ?o ?p) (Ok ?p))))
  (:action go :parameters (?t) :precondition (not (Busy ?t)) :effect (At x p9)))"""


def _support(static, fluents, certified):
    dom = parse_domain(DOMAIN)
    index = FactIndex(static)
    objects = {o: "object" for f in (*static, *fluents) for o in f[1:]}
    sup = Support(dom, index, dict.fromkeys(certified), objects)
    return dom, sup, sup.initial(list(fluents))


def test_a_negated_derived_atom_relies_on_every_test_behind_it_in_this_state():
    free = [("free", "t1", "a", "p1"), ("free", "t1", "b", "p2"), ("free", "t1", "c", "p3")]
    _dom, sup, state = _support(free, [("at", "a", "p1"), ("at", "b", "p2")], free)
    # c stands nowhere in this state: its test is not needed
    assert list(sup.of(state, ("not", ("busy", "t1")), {})) == free[:2]
    # and an atom that does not hold has no support
    assert sup.of(state, ("busy", "t1"), {}) is None


def test_a_missing_test_makes_the_negation_false():
    _dom, sup, state = _support([("free", "t1", "a", "p1")], [("at", "a", "p1"), ("at", "b", "p2")], [])
    assert sup.of(state, ("not", ("busy", "t1")), {}) is None


def test_forall_imply_and_the_cheapest_witness():
    ok = [("ok", "p1"), ("ok", "p2")]
    _dom, sup, state = _support(ok, [("at", "a", "p1"), ("at", "b", "p2")], ok[1:])  # (ok p1) was in :init
    formula = ("forall", ("?o", "?p"), ("imply", ("at", "?o", "?p"), ("ok", "?p")))
    assert list(sup.of(state, formula, {})) == [("ok", "p2")]
    # exists: a witness that needs no certified fact is preferred
    assert sup.of(state, ("exists", ("?p",), ("near", "?p")), {}) == {}


def test_negation_normal_form():
    # the negation is pushed down to atoms and quantifiers, so a universal's bindings are the matches of
    # its plain atoms (what stands in the state), not every tuple of objects
    f = ("forall", ("?b",), ("imply", ("and", ("pose", "?b"), ("at", "?b")), ("free", "?b")))
    assert normalize(f) == (
        "not",
        (
            "exists*",
            (("?b", "object"),),
            ("and", ("and", ("pose", "?b"), ("at", "?b")), ("not", ("free", "?b"))),
        ),
    )
    assert normalize(("not", ("or", ("p",), ("not", ("q",))))) == ("and", ("not", ("p",)), ("q",))
    assert normalize(("not", ())) == ("or",)


def test_effects_give_the_next_state_and_successors_are_shared():
    dom, sup, state = _support([], [], [])
    act = dom.actions["go"]
    nxt = sup.successor(state, act, ("t1",), {"?t": "t1"})
    assert ("at", "x", "p9") in nxt.fluents and sup.successor(state, act, ("t1",), {"?t": "t1"}) is nxt


SELF = """(define (domain m)
  (:requirements :strips :typing :equality)
  (:types conf body)
  (:predicates (At ?q - conf) (Holds ?b - body) (Ready))
  (:action move :parameters (?a - conf ?b - conf) :precondition (At ?a)
    :effect (and (At ?b) (not (At ?a)) (not (Ready))))
  (:action swap :parameters (?a - conf ?b - body) :precondition (At ?a)
    :effect (and (Holds ?b) (not (At ?a))))
  (:action step :parameters (?a - conf ?b - conf) :precondition (and (At ?a) (not (= ?a ?b)))
    :effect (and (At ?b) (not (At ?a)))))"""


def test_self_moves_get_an_inequality_unless_the_domain_has_one():
    dom = forbid_self_moves(parse_domain(SELF))
    assert dom.actions["move"].precondition == ("and", ("at", "?a"), ("not", ("=", "?a", "?b")))
    assert dom.actions["swap"].precondition == ("at", "?a")  # different predicates: not a move
    assert dom.actions["step"].precondition == ("and", ("at", "?a"), ("not", ("=", "?a", "?b")))


def test_universal_conditions_compile_to_negated_auxiliary_predicates():
    dom = compile_universals(
        parse_domain(DOMAIN.replace("(not (Busy ?t))", "(forall (?o ?p) (imply (At ?o ?p) (Free ?t ?o ?p)))"))
    )
    pre = dom.actions["go"].precondition
    assert pre == ("not", ("etamp-aux-1", "?t"))
    aux = next(a for a in dom.axioms if a.name == "etamp-aux-1")
    assert aux.params == (("?t", "object"),)
    assert aux.body == (
        "exists",
        ("?o", "?p"),
        ("and", ("at", "?o", "?p"), ("not", ("free", "?t", "?o", "?p"))),
    )


def test_the_sure_goal_needs_certain_facts_and_uncertain_predicates_come_from_tests():
    dom = parse_domain(DOMAIN)
    streams = parse_streams("""(define (stream s)
      (:stream test-ok :inputs (?p) :domain (Spot ?p) :certified (Ok ?p))
      (:stream sample :inputs (?t) :domain (Tool ?t) :outputs (?o ?p) :certified (Free ?t ?o ?p)))""")
    assert uncertain_predicates(dom, streams) == {"ok"}
    cert = Certainty(dom, {"ok"})
    assert cert.sure(("near", "p1")) == ("etamp-sure-near", "p1")
    (ax,) = cert.axioms
    assert ax.body == (
        "exists",
        ("?o",),
        ("and", ("at", "?o", "?p"), ("and", ("ok", "?p"), ("etamp-sure-ok", "?p"))),
    )
    # under a negation, "not possibly": the optimistic atom stays as it is
    assert cert.sure(("not", ("ok", "p1"))) == ("not", ("ok", "p1"))
