"""Explicit communication without a world: the single-reply rule, the winner rules, the
Hello wire format with bad input, and the broadcast election with takeover (thesis 4.6,
4.7, 6.2.4; Iske and Rueckert 2001), on a fake radio with loss and a fake clock."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from clustering.bodies import robots_seen
from clustering.broadcaster import PERIOD_S, READING_S, TIMEOUT_S, BroadcastNode, Point
from clustering.communicator import answer_call, answers, partner_among, robot_ahead
from clustering.election import Election
from clustering.framesync import Sighting
from clustering.hello import (
    CALL_FRESH_S,
    Hello,
    HelloInbox,
    Rule,
    Standing,
    beats,
    identify_partner,
    parse_hello,
)
from clustering.sir import Pose2
from clustering.vision import default_tables
from robotics.imagefilter import ImageFilter
from robotics.psds import PsdReading
from robotics.radio import Message
from world.errors import PayloadError
from world.model import Pose, Scenario
from world.sim import Simulation


def hello(sender: int, t: float = 10.0, density: float = 0.5, founded: float = 3.0) -> Hello:
    return Hello(
        sender,
        t,
        Sighting(Pose2(0.1, -0.2, 30.0), 170.0),
        0.2,
        Standing(sender, True, density, founded),
        t + 2.0,
        t - 1.0,
    )


# the single-reply rule ---------------------------------------------------------------------------
def test_no_reply_aborts() -> None:
    assert identify_partner([]) is None


def test_replies_from_several_robots_abort() -> None:
    assert identify_partner([hello(2), hello(3)]) is None
    assert identify_partner([hello(2, 10.0), hello(3, 10.5), hello(2, 11.0)]) is None


def test_exactly_one_robot_replying_is_the_partner_and_its_latest_word_counts() -> None:
    only = identify_partner([hello(4, 10.0), hello(4, 11.0)])
    assert only is not None and only.sender == 4 and only.t_sent == 11.0


def test_a_reply_that_fits_no_meeting_with_this_robot_is_not_counted() -> None:
    """Robot 2 faces us (compass 170 against our 350) at our range; robot 3 met someone
    else near by, robot 4 faces us from 0.3 m.  Only robot 2 fits, so it is the partner."""
    own = Sighting(Pose2(0.0, 0.0, 0.0), 350.0)
    other = replace(hello(3), sighting=Sighting(Pose2(0.0, 0.0, 0.0), 80.0))
    far = replace(hello(4), range_m=0.3)
    partner = partner_among([hello(2), other, far], own, 0.2)
    assert partner is not None and partner.sender == 2
    assert partner_among([other, far], own, 0.2) is None  # none fits
    assert partner_among([hello(2), replace(hello(5), range_m=0.24)], own, 0.2) is None  # two


# which cluster point wins -------------------------------------------------------------------------
def test_the_denser_point_wins_under_the_density_rule() -> None:
    dense, sparse = Standing(5, True, 0.9, 100.0), Standing(2, True, 0.4, 10.0)
    assert beats(dense, sparse, Rule.DENSER) and not beats(sparse, dense, Rule.DENSER)


def test_the_older_point_wins_under_the_age_rule() -> None:
    dense, old = Standing(5, True, 0.9, 100.0), Standing(2, True, 0.4, 10.0)
    assert beats(old, dense, Rule.OLDER) and not beats(dense, old, Rule.OLDER)


@pytest.mark.parametrize("rule", list(Rule))
def test_a_known_point_beats_none_and_exactly_one_robot_wins(rule: Rule) -> None:
    rng = np.random.default_rng(3)
    none = Standing(1, False, 0.0, 0.0)  # a robot without a point has "founded" it at 0
    assert beats(Standing(9, True, 0.01, 500.0), none, rule)
    for _ in range(200):
        a = Standing(
            1, bool(rng.integers(2)), float(rng.choice([0.3, 0.6])), float(rng.choice([5, 9]))
        )
        b = Standing(
            2, bool(rng.integers(2)), float(rng.choice([0.3, 0.6])), float(rng.choice([5, 9]))
        )
        assert beats(a, b, rule) != beats(b, a, rule)  # both robots reach one verdict


# answering a call ------------------------------------------------------------------------------
def test_a_call_is_answered_from_where_the_caller_faces_at_its_range() -> None:
    call = hello(2)  # the caller heads 170 degrees by the compass, 0.2 m from its partner
    assert answers(call, 310.0, 40.0, 0.2)  # seen ahead-left, towards 350 degrees
    assert answers(call, 350.0 + 40.0, -30.0, 0.25)  # within the tolerances
    assert not answers(call, 310.0, -40.0, 0.2)  # seen ahead-right: 270 degrees
    assert not answers(call, 310.0, 40.0, 0.35)  # too far for the caller's range


def test_only_recent_calls_of_robots_still_listening_are_open() -> None:
    inbox = HelloInbox(None)  # type: ignore[arg-type]  # no radio: take() is fed directly
    for h in (hello(2, t=10.0), hello(3, t=9.0)):
        inbox.recent.append(h)
    assert [h.sender for h in inbox.calls(10.5)] == [2]
    assert inbox.calls(11.2) == []  # sent more than CALL_FRESH_S ago
    assert CALL_FRESH_S == 1.0


@dataclass
class FakeDrive:
    heading_deg: float
    reads: int = 0

    async def compass(self) -> float:
        self.reads += 1
        return self.heading_deg


def robot_beside(front: float, left: float, right: float, compass: float) -> tuple[Any, Any]:
    """Stand-ins for the Devices and SIR that `answer_call` reads: clock, id, compass, PSDs."""
    d = SimpleNamespace(
        robot_id=7, timer=SimpleNamespace(now=lambda: 10.5), drive=FakeDrive(compass)
    )
    return d, SimpleNamespace(psd=PsdReading(front, left, right, 10.5))


async def test_an_exploring_robot_answers_the_robot_beside_it_calling() -> None:
    inbox = HelloInbox(None)  # type: ignore[arg-type]
    inbox.recent.append(hello(2, t=10.0))
    d, sir = robot_beside(0.9, 0.08, 0.9, 310.0)  # the caller on the front-left PSD
    assert await answer_call(inbox, d, sir)
    d, sir = robot_beside(0.9, 0.9, 0.08, 310.0)  # something on the front-right instead
    assert not await answer_call(inbox, d, sir)
    d, sir = robot_beside(0.9, 0.9, 0.9, 310.0)  # nothing near: the compass is not read
    assert not await answer_call(inbox, d, sir) and d.drive.reads == 0


async def test_a_robot_does_not_answer_its_own_call() -> None:
    inbox = HelloInbox(None)  # type: ignore[arg-type]
    inbox.recent.append(hello(7, t=10.0))
    d, sir = robot_beside(0.9, 0.08, 0.9, 310.0)
    assert not await answer_call(inbox, d, sir)


# a robot in front, by the camera ---------------------------------------------------------------
def seen_from(sim: Simulation) -> np.ndarray:
    """The robot bodies in robot 1's camera frame, with the scenario's camera noise."""
    sim.record(1).rng = np.random.default_rng(4)
    return robots_seen(sim.camera_frame(1), default_tables(), ImageFilter())


@pytest.mark.parametrize("gap", [0.08, 0.12, 0.2])
def test_a_robot_faced_at_the_psd_range_is_in_view(gap: float) -> None:
    """After `_keep_distance` the gap is 8 to 15 cm; the centre range is gap + diameter."""
    sim = Simulation(Scenario())
    sim.spawn(1, Pose(0.6, 1.0, 0.0))
    sim.spawn(2, Pose(0.72 + gap, 1.02, 2.0))
    assert robot_ahead(seen_from(sim), gap + 0.12)


@pytest.mark.parametrize(
    "other",
    [None, Pose(0.9, 1.2, 0.0)],  # only the wall ahead; a robot in view, but off to the side
)
def test_a_wall_is_not_a_robot_in_front(other: Pose | None) -> None:
    sim = Simulation(Scenario(width=1.0, height=2.0))
    sim.spawn(1, Pose(0.76, 1.0, 0.0))  # 0.12 m between its rim and the right wall
    if other is not None:
        sim.spawn(2, other)
    assert not robot_ahead(seen_from(sim), 0.24)


# the wire format, and bad input ------------------------------------------------------------------
class QuietRadio:
    """All HelloInbox.take needs of a radio: the own id, for its log line."""

    id = 1


def test_a_hello_survives_the_radio() -> None:
    sent = hello(7)
    got = parse_hello(Message(7, sent.body(), sent.t_sent, True))
    assert got == sent


@pytest.mark.parametrize(
    "change",
    [
        {"kind": "announce"},
        {"pose": [1.0, 2.0]},
        {"pose": "here"},
        {"density": -1.0},
        {"density": "dense"},
        {"known": 1},
        {"range": 1e9},
        {"compass": None},
        {"until": True},
    ],
)
def test_malformed_hellos_are_counted_and_ignored(change: dict[str, Any]) -> None:
    body = {**hello(3).body(), **change}
    with pytest.raises(PayloadError):
        parse_hello(Message(3, body, 1.0, True))
    inbox = HelloInbox(QuietRadio())  # type: ignore[arg-type]
    inbox.take(Message(3, body, 1.0, True))
    assert inbox.rejected["malformed"] == 1 and not inbox.recent


def test_random_junk_never_raises() -> None:
    rng = np.random.default_rng(5)
    values: list[Any] = [None, True, 3, -1e300, "x" * 300, [], [1, 2, 3], {"a": 1}, 0.5]
    inbox = HelloInbox(QuietRadio())  # type: ignore[arg-type]
    node = BroadcastNode(1, 0.0)
    keys = [*hello(1).body(), "point", "founded"]
    for i in range(2000):
        body = {str(rng.choice(keys)): values[int(rng.integers(len(values)))] for _ in range(4)}
        if i % 2:
            body["kind"] = str(rng.choice(["hello", "announce", "report", "?"]))
        inbox.take(Message(2, body, 1.0, True))
        node.receive(2, body, 1.0)
    assert inbox.rejected["malformed"] + len(inbox.recent) >= 1
    assert node.rejected["malformed"] > 0


# the election ---------------------------------------------------------------------------------------
def test_a_lone_robot_claims_after_one_timeout() -> None:
    e = Election(4, started_at=0.0, timeout_s=8.0)
    assert e.leader(7.9) is None
    assert e.leading(8.0)


def test_the_lowest_id_heard_leads_and_a_higher_claimant_falls_silent() -> None:
    e = Election(3, started_at=0.0, timeout_s=8.0)
    assert e.leading(10.0)
    e.announced(5, 10.0)
    assert e.leading(10.0)  # 5 steps down when it hears 3
    e.announced(1, 11.0)
    assert e.leader(11.0) == 1 and not e.leading(11.0)
    assert e.leader(19.0) == 1 and e.leading(19.1)  # 1 silent for a timeout: 3 takes over


@dataclass
class FakeSwarm:
    """Broadcast nodes on a lossy in-memory radio, stepped on one simulated clock."""

    ids: list[int]
    loss: float
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(7))
    now: float = 0.0
    nodes: dict[int, BroadcastNode] = field(default_factory=dict)
    own: dict[int, Point | None] = field(default_factory=dict)
    sent: dict[int, list[tuple[float, str]]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for i in self.ids:
            self.join(i)

    def join(self, robot_id: int) -> None:
        self.nodes[robot_id] = BroadcastNode(robot_id, self.now)
        self.own[robot_id] = None
        self.sent[robot_id] = []

    def kill(self, robot_id: int) -> None:
        del self.nodes[robot_id]

    def run(self, seconds: float, step: float = 0.5) -> None:
        end = self.now + seconds
        while self.now < end:
            self.now += step
            for rid, node in list(self.nodes.items()):
                for to, body in node.outgoing(self.now, self.own[rid]):
                    self.sent[rid].append((self.now, body["kind"]))
                    for other, peer in self.nodes.items():
                        if (
                            other != rid
                            and (to is None or to == other)
                            and self.rng.random() >= self.loss
                        ):
                            peer.receive(rid, body, self.now)
                wanted = node.wanted(self.own[rid])
                if wanted is not None:  # what Adopting does before the next behaviour
                    self.own[rid] = wanted

    def announcers(self, since: float) -> set[int]:
        return {
            rid
            for rid, log in self.sent.items()
            for t, kind in log
            if kind == "announce" and t >= since
        }


@pytest.mark.parametrize("loss", [0.0, 0.3])
def test_one_broadcaster_spreads_the_densest_point_and_it_survives_the_broadcaster(
    loss: float,
) -> None:
    swarm = FakeSwarm([1, 2, 3, 4], loss)
    swarm.run(30.0)
    assert swarm.announcers(since=20.0) == {1}  # only one robot broadcasts
    swarm.own[3] = Point(0.5, -0.4, 0.8, 12.0)  # robot 3 founds a dense cluster
    swarm.own[4] = Point(-0.6, 0.2, 0.3, 5.0)  # robot 4 a sparse one
    swarm.run(40.0)
    dense = swarm.own[3]
    assert all(holds(swarm.own[r], dense) for r in (1, 2, 4)), swarm.own
    swarm.kill(1)  # the broadcaster fails
    swarm.run(TIMEOUT_S + 3 * PERIOD_S)
    assert swarm.announcers(since=swarm.now - 2 * PERIOD_S) == {2}  # the next lowest id took over
    node = swarm.nodes[2]
    assert node.best is not None and math.hypot(node.best.x - 0.5, node.best.y + 0.4) < 1e-9
    assert all(holds(swarm.own[r], dense) for r in (2, 3, 4))  # the point was retained
    swarm.join(1)  # it comes back: it hears 2 first, then claims, and 2 falls silent
    swarm.run(TIMEOUT_S + 3 * PERIOD_S)
    assert swarm.announcers(since=swarm.now - 2 * PERIOD_S) == {1}
    assert holds(swarm.own[1], dense)


def holds(own: Point | None, point: Point | None) -> bool:
    """The same point, its density the mean of readings equal to a float's rounding."""
    return (
        own is not None
        and point is not None
        and (own.x, own.y, own.founded_at) == (point.x, point.y, point.founded_at)
        and own.density == pytest.approx(point.density)
    )


def leader_at(now: float) -> BroadcastNode:
    node = BroadcastNode(1, 0.0)
    assert node.leading(now)
    return node


def report(node: BroadcastNode, sender: int, x: float, y: float, dens: float, now: float) -> None:
    node.receive(sender, Point(x, y, dens, 1.0).body("report"), now)


def test_reports_of_the_best_cluster_neither_move_it_nor_set_its_density_alone() -> None:
    node = leader_at(10.0)
    report(node, 2, 0.50, 0.50, 0.80, 10.0)
    report(node, 3, 0.62, 0.41, 1.20, 11.0)  # the same cluster, denser, from another frame
    report(node, 4, 0.41, 0.58, 0.56, 12.0)  # the same cluster, a sparse view of it
    assert node.best is not None
    assert (node.best.x, node.best.y) == (0.50, 0.50)
    assert node.best.density == pytest.approx((0.80 + 1.20 + 0.56) / 3)
    report(node, 5, -0.6, -0.6, 0.90, 13.0)  # a rival no denser than the mean: not taken
    assert (node.best.x, node.best.y) == (0.50, 0.50)
    report(node, 5, -0.6, -0.6, 1.10, 14.0)  # clearly denser than the mean: taken
    assert (node.best.x, node.best.y) == (-0.6, -0.6) and node.best.density == 1.10


def test_a_reading_of_a_robot_no_longer_reporting_is_forgotten() -> None:
    node = leader_at(10.0)
    report(node, 2, 0.5, 0.5, 0.4, 10.0)  # robot 2 dies after this report
    report(node, 3, 0.5, 0.5, 1.0, 11.0)
    report(node, 3, 0.5, 0.5, 1.2, 10.0 + READING_S)
    assert node.best is not None and node.best.density == pytest.approx(0.8)
    report(node, 3, 0.5, 0.5, 1.2, 11.0 + READING_S)
    assert node.best.density == pytest.approx(1.2)


def test_radio_traffic_stays_low() -> None:
    swarm = FakeSwarm([1, 2, 3, 4, 5, 6], 0.0)
    for r in swarm.ids:
        swarm.own[r] = Point(0.0, 0.0, 0.5, 1.0)
    swarm.run(600.0)
    per_robot_minute = sum(len(v) for v in swarm.sent.values()) / 6 / 10.0
    assert per_robot_minute < 12.0  # one announcement per period, one report per 10 s
