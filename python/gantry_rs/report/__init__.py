"""Tables, figures and the HTML/Markdown report of the paper's study.

Its parts: :mod:`.tables` (every table, computed from the runs),
:mod:`.figures` (drawing only, from data handed in) and :mod:`.render`
(the figure jobs, and writing the report). Needs the ``report`` extra
(matplotlib, scipy): ``pip install 'gantry_rs[report]'``.
"""

from .figures import _CANVASES, fig_contours, fig_learning, fig_tracking
from .render import Report, require_report_extra, write_report
from .tables import presets_table, study_tables, table4, table5, to_html_table, to_markdown

__all__ = [
    "write_report",
    "Report",
    "presets_table",
    "study_tables",
    "table4",
    "table5",
    "to_markdown",
    "to_html_table",
    "fig_contours",
    "fig_learning",
    "fig_tracking",
    "require_report_extra",
    "_CANVASES",
]
