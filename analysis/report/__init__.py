"""The sweep analysis and its report.

:mod:`.pipeline` (dwells -> responses -> onset per angle), :mod:`.theory` (the theory data set to overlay),
:mod:`.plots` (the paper's figures) and :mod:`.document` (the Markdown report).
"""

__all__: list[str] = []
