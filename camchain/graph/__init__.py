"""The gtsam back end: consensus start (`consensus`), the robust between-factor solve
(`solve`), the outlier / P3P-ambiguity loop around it (`outliers`), the joint per-LED
refinement (`bundle`), the Cramér–Rao bound of the same graph at the truth (`bound`), the tether's smooth-bend prior (`tether_prior`), and the
localiser's own account of why a node ahead was not seen (`visibility`), the aiding
sensors' factors (`aiding`: gravity, depth, heading, chord). Imports the
data model only (relative poses arrive as `Link`s, pixels as `LedObservation`s).
"""

from camchain.graph.aiding import aiding_factors, chord_factor, depth_factor, gravity_factor, heading_factor
from camchain.graph.bound import ChainBound, cramer_rao_bound
from camchain.graph.bundle import LedObservation, build_led_graph, refine_with_leds
from camchain.graph.consensus import ConsensusStart, consensus_start
from camchain.graph.outliers import solve_rejecting_outliers
from camchain.graph.solve import ChainEstimate, ExtraFactors, Link, solve_chain
from camchain.graph.tether_prior import bend_residual, smooth_bend_factor
from camchain.graph.visibility import diagnose_unseen

__all__ = [
    "aiding_factors", "chord_factor", "depth_factor", "gravity_factor", "heading_factor",
    "ChainBound", "ChainEstimate", "ConsensusStart", "ExtraFactors", "build_led_graph", "cramer_rao_bound", "LedObservation", "Link", "bend_residual", "consensus_start",
    "diagnose_unseen", "refine_with_leds", "smooth_bend_factor", "solve_chain", "solve_rejecting_outliers",
]
