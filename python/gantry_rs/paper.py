"""The paper's published numbers (Table 5, simulation; Table 6, the same
gains on the real gantry, its section 5.4), for side-by-side tables and the
held-out comparison of ``gantry_rs.experiments``; tests never use them as
expected outputs of this simulator."""

from __future__ import annotations

from typing import Dict, Tuple

import polars as pl

__all__ = ["TABLE5", "TABLE6", "table5", "table6"]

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


#: Table 6 (the machine): contour -> algorithm -> (ATE um, TESD um, ITAE).
TABLE6: Dict[str, Dict[str, Tuple[float, float, float]]] = {
    "circle": {
        "PSO": (12.33468, 19.06461, 1000.13697),
        "IWO": (22.55877, 39.85242, 1018.96457),
        "BBO": (13.65512, 15.22419, 1009.078),
        "GWO": (7.93084, 8.69547, 998.86251),
    },
    "heart": {
        "PSO": (17.05340, 23.22570, 1011.88779),
        "IWO": (23.88164, 36.07943, 1015.39364),
        "BBO": (18.09240, 27.08182, 1008.25875),
        "GWO": (9.09414, 16.49567, 994.75943),
    },
    "star": {
        "PSO": (19.17965, 21.18270, 997.62259),
        "IWO": (23.93769, 29.72738, 1007.70703),
        "BBO": (21.82199, 24.02363, 1009.45364),
        "GWO": (14.13845, 15.14002, 993.72111),
    },
    "bow": {
        "PSO": (16.95719, 28.80572, 1018.65117),
        "IWO": (23.79299, 42.70955, 1018.99118),
        "BBO": (23.44690, 39.53237, 1014.40448),
        "GWO": (14.36346, 24.53757, 976.54349),
    },
    "average": {
        "PSO": (16.38123, 23.06968, 1007.07463),
        "IWO": (23.54277, 37.092195, 1015.26410),
        "BBO": (19.25410, 26.46550, 1010.29870),
        "GWO": (11.38172, 16.21718, 990.97163),
    },
}


def table6() -> pl.DataFrame:
    """Table 6 as a long DataFrame: algorithm, contour, machine_ate,
    machine_tesd, machine_itae."""
    rows = [
        {
            "algorithm": a,
            "contour": c,
            "machine_ate": v[0],
            "machine_tesd": v[1],
            "machine_itae": v[2],
        }
        for c, by_alg in TABLE6.items()
        for a, v in by_alg.items()
    ]
    return pl.DataFrame(rows)
