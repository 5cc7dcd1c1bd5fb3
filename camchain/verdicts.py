"""What the localiser can vouch for: a solved chain that contradicts a link it kept, or
places a node beyond the tether's reach, is flagged "inconsistent" from there on; and
the second opinion that a contradicting link asks for."""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from camchain.graph.solve import ChainEstimate
from camchain.spec import ChainSpec

log = logging.getLogger(__name__)

#: A link the solve kept (the last one into its node) whose LEDs disagree with the
#: solved chain this much (χ², about 10× the rejection threshold) shows the solution
#: contradicts its own measurements: nothing from that node on can be vouched for.
INCONSISTENT_LINK_CHI2 = 300.0

#: How many contradicting links one localisation may set aside for a second solve.
MAX_SECOND_OPINIONS = 3


def first_contradiction(estimate: ChainEstimate, reports: dict[tuple[int, int], Any]) -> tuple[tuple[int, int], float] | None:
    """The used link nearest the base (by the node it places) whose χ² against the
    solved chain exceeds `INCONSISTENT_LINK_CHI2`, with that χ²; None if none."""
    bad = [(key, chi2) for key, chi2 in estimate.link_chi2.items()
           if chi2 > INCONSISTENT_LINK_CHI2 and key in reports and reports[key].used]
    return min(bad, key=lambda kv: kv[0][1]) if bad else None


def second_opinion_holds(
    first: ChainEstimate, first_reports: dict[tuple[int, int], Any],
    second: ChainEstimate, second_reports: dict[tuple[int, int], Any], culprit: tuple[int, int],
) -> bool:
    """Whether the solve without the contradicting link ``culprit`` replaces the first.

    The contradiction says a wrong link outweighed a right one, not which is which: a
    triplet with one foreign LED (another node's, where a side LED is hidden) keeps its
    node while the right link beside it is rejected. Set aside, the wrong link's rivals
    come back. So the second replaces the first if it agrees with its links and loses no
    other: it must use as many links besides the culprit (which the first counted), place
    as many nodes, and contradict none of its links up to the culprit's node. A node
    still placed has another view, so the culprit was one link against the rest, the
    case of outlier rejection by consensus (RANSAC: Fischler & Bolles 1981)."""
    def used(reports: dict[tuple[int, int], Any]) -> int:
        return sum(1 for r in reports.values() if r.used)

    later = first_contradiction(second, second_reports)
    return (used(second_reports) >= used(first_reports) - 1
            and len(second.world_from_node) >= len(first.world_from_node)
            and (later is None or later[0][1] > culprit[1]))


def flag_inconsistent(estimate: ChainEstimate, reports: dict[tuple[int, int], Any]) -> None:
    """Mark every node from the first self-contradicting link on as "inconsistent"
    (kept, but not vouched for: a wrong link elsewhere outweighed a right one)."""
    found = first_contradiction(estimate, reports)
    if found is None:
        return
    (i, j), chi2 = found
    log.warning("link %d->%d contradicts the solved chain (χ² = %.0f): nodes %d.. flagged inconsistent", i, j, chi2, j)
    for node in estimate.world_from_node:
        if node >= j:
            estimate.status[node] = f"inconsistent (link {i}→{j} contradicts the chain, χ² = {chi2:.0f})"


#: Slack on the tether's reach (m): a node may not be estimated farther from the base than
#: its arc length along the tether plus this (the base's clamp and the nodes' bodies).
REACH_SLACK_M = 0.5


def flag_beyond_reach(chain: ChainSpec, estimate: ChainEstimate) -> None:
    """Mark every node from the first one estimated farther from the base than the tether
    could reach (its straight-line distance exceeds its arc length) as "inconsistent":
    physically impossible, so nothing from there on can be vouched for."""
    base = estimate.world_from_node.get(0)
    if base is None:
        return
    arcs = chain.arc_lengths_m
    for node in sorted(estimate.world_from_node):
        distance = float(np.linalg.norm(estimate.world_from_node[node][:3, 3] - base[:3, 3]))
        if distance > arcs[node] + REACH_SLACK_M:
            log.warning("node %d is estimated %.1f m from the base, beyond its %.1f m of tether: nodes %d.. "
                        "flagged inconsistent", node, distance, arcs[node], node)
            for later in estimate.world_from_node:
                if later >= node and not estimate.status[later].startswith("inconsistent"):
                    estimate.status[later] = (f"inconsistent (node {node} estimated {distance:.1f} m from the base, "
                                              f"beyond its {arcs[node]:.1f} m of tether)")
            return


