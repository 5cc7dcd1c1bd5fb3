"""The outlier and ambiguity loop around the between-factor solve: consensus start,
solve, drop the worst link of each neighbourhood that fails its χ² test, resolve P3P
ambiguity against the chain, solve again; finally readmit what the estimate no longer
contradicts."""

from __future__ import annotations

import numpy as np

from camchain.geometry import invert_pose
from camchain.graph.consensus import consensus_start
from camchain.graph.solve import (
    OUTLIER_CHI2_6DOF,
    ChainEstimate,
    ExtraFactors,
    Link,
    floored_covariance,
    relative_chi2,
    solve_chain,
    worst_per_neighbourhood,
)
from camchain.spec import ChainSpec


def solve_rejecting_outliers(
    chain: ChainSpec,
    links: list[Link],
    *,
    robust: bool,
    bend_sigma_rad: float | None,
    max_rounds: int = 20,
    no_bend_prior: set[tuple[int, int]] | None = None,
    extra_factors: ExtraFactors | None = None,
) -> tuple[ChainEstimate, dict[tuple[int, int], float | str]]:
    """Consensus start, then solve, drop the worst link of each neighbourhood that
    fails the χ² test, and solve again; finally readmit what the estimate no longer
    contradicts.

    Only the worst per neighbourhood, because one wrong link (a swapped correspondence)
    drags its neighbours' residuals up too; removing the worst first spares the others.
    Returns the estimate and, per rejected link, its χ² (or the consensus's reason).
    """
    alternatives = {(ln.from_id, ln.to_id): ln.alternatives for ln in links}
    start = consensus_start(chain.node_count, links, chain.world_from_base, bend_sigma_rad)
    rejected: dict[tuple[int, int], float | str] = dict(start.rejected)
    kept = list(start.links)

    last: list[tuple[list[Link], ChainEstimate]] = []  # the last solve and its links

    def solve(with_marginals: bool) -> ChainEstimate:
        # The same links as the last solve (no link dropped, switched or readmitted
        # since): the same optimum, so only its marginals are new (zero iterations).
        # Otherwise the solve starts from the last optimum, which differs from the new
        # one only where the dropped, switched or readmitted links pulled (each round used
        # to restart from the consensus start: 80 LM iterations instead of 35 on the
        # 121-node s-curve, the same refined chain to 1e-7 m on the benchmark's seven cases).
        same = bool(last) and len(last[0][0]) == len(kept) and all(a is b for a, b in zip(last[0][0], kept))
        if same and not with_marginals:
            return last[0][1]
        estimate = solve_chain(
            chain.node_count, kept, chain.world_from_base, robust=robust,
            bend_sigma_rad=bend_sigma_rad, marginals=with_marginals,
            initial_world_from_node=last[0][1].world_from_node if last else start.world_from_node,
            no_bend_prior=no_bend_prior, extra_factors=extra_factors, max_iterations=0 if same else 100,
        )
        if same:
            estimate.iterations = last[0][1].iterations
        last[:] = [(list(kept), estimate)]
        return estimate

    for _ in range(max_rounds):
        estimate = solve(False)
        if switch_ambiguous(kept, alternatives, estimate):
            continue
        if not _drop_worst(kept, estimate, rejected):
            break
        kept = [ln for ln in kept if (ln.from_id, ln.to_id) not in rejected]
    if rejected:
        kept.extend(_readmit(solve(False), links, rejected))
    estimate = solve(True)
    estimate.rejected_links = set(rejected)
    return estimate, rejected


def _drop_worst(kept: list[Link], estimate: ChainEstimate, rejected: dict[tuple[int, int], float | str]) -> bool:
    """Move the worst failing link of each neighbourhood into ``rejected``; False if
    none fails.

    Never drop the last link into a node: with nothing left to contradict it, a link's
    χ² says more about the rest of the estimate than about the link.
    """
    incoming: dict[int, int] = {}
    for ln in kept:
        incoming[ln.to_id] = incoming.get(ln.to_id, 0) + 1
    chi2 = {key: estimate.link_chi2[key] for key in estimate.rejected_links if incoming.get(key[1], 0) > 1}
    if not chi2:
        return False
    for key in worst_per_neighbourhood(chi2):
        if incoming[key[1]] > 1:
            rejected[key] = chi2[key]
            incoming[key[1]] -= 1
    return True


def _readmit(
    final: ChainEstimate, links: list[Link], rejected: dict[tuple[int, int], float | str]
) -> list[Link]:
    """The rejected links the final estimate no longer contradicts (one may have been
    dropped while a worse link was still pulling its neighbourhood out of shape); they
    leave ``rejected``."""
    by_key = {(ln.from_id, ln.to_id): ln for ln in links}
    back = []
    for key in list(rejected):
        ln = by_key[key]
        if ln.from_id in final.world_from_node and ln.to_id in final.world_from_node:
            predicted = invert_pose(final.world_from_node[ln.from_id]) @ final.world_from_node[ln.to_id]
            if relative_chi2(ln.node_i_from_node_j, floored_covariance(ln), predicted) < OUTLIER_CHI2_6DOF:
                back.append(ln)
                del rejected[key]
    return back


def switch_ambiguous(
    links: list[Link],
    alternatives: dict[tuple[int, int], tuple[tuple[np.ndarray, np.ndarray], ...]],
    estimate: ChainEstimate,
) -> bool:
    """Resolve P3P ambiguity with the chain: give each ambiguous link the solution that
    agrees best (least χ²) with the current estimate. True if any link changed."""
    changed = False
    for n, link in enumerate(links):
        alts = alternatives.get((link.from_id, link.to_id), ())
        if len(alts) < 2 or link.from_id not in estimate.world_from_node or link.to_id not in estimate.world_from_node:
            continue
        predicted = invert_pose(estimate.world_from_node[link.from_id]) @ estimate.world_from_node[link.to_id]
        costs = [relative_chi2(measured, floored_covariance(Link(0, 0, measured, cov)), predicted) for measured, cov in alts]
        best = int(np.argmin(costs))
        current = relative_chi2(link.node_i_from_node_j, floored_covariance(link), predicted)
        if costs[best] < 0.5 * current:
            links[n] = Link(link.from_id, link.to_id, alts[best][0], alts[best][1], ambiguous=link.ambiguous)
            changed = True
    return changed
