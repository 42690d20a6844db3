"""The paper's published numbers (Table 5, simulation), for side-by-side
tables only; tests never use them as expected outputs of this simulator."""

from __future__ import annotations

from typing import Dict, Tuple

import polars as pl

__all__ = ["TABLE5", "table5"]

#: Table 5: contour -> algorithm -> (ATE um, TESD um, ITAE).
TABLE5: Dict[str, Dict[str, Tuple[float, float, float]]] = {
    "circle": {
        "PSO": (1.4719, 3.2174, 728.4400),
        "IWO": (0.9100, 1.6635, 689.4438),
        "BBO": (1.5367, 3.0456, 732.9247),
        "GWO": (1.1919, 1.4536, 732.1176),
    },
    "heart": {
        "PSO": (1.3767, 7.3135, 687.1533),
        "IWO": (1.2314, 5.5600, 662.0899),
        "BBO": (1.4962, 7.7701, 706.2485),
        "GWO": (1.2854, 4.7161, 716.1556),
    },
    "star": {
        "PSO": (2.9381, 9.7067, 758.2886),
        "IWO": (2.9195, 6.0844, 732.7888),
        "BBO": (2.9834, 9.8334, 822.2761),
        "GWO": (2.8224, 6.8502, 800.8768),
    },
    "bow": {
        "PSO": (6.2185, 30.6246, 726.3240),
        "IWO": (2.0803, 12.5113, 686.4565),
        "BBO": (5.9139, 27.0573, 778.0170),
        "GWO": (5.0548, 18.6534, 795.2960),
    },
    "average": {
        "PSO": (3.0013, 12.7156, 725.0515),
        "IWO": (1.7852, 6.4548, 692.6948),
        "BBO": (2.9826, 11.9266, 759.8666),
        "GWO": (2.5886, 7.9183, 761.1115),
    },
}


def table5() -> pl.DataFrame:
    """Table 5 as a long DataFrame: algorithm, contour, paper_ate, paper_tesd, paper_itae."""
    rows = [
        {"algorithm": a, "contour": c, "paper_ate": v[0], "paper_tesd": v[1], "paper_itae": v[2]}
        for c, by_alg in TABLE5.items()
        for a, v in by_alg.items()
    ]
    return pl.DataFrame(rows)
