"""The CLI's summary tables: compact (no outer box, the box's one space between columns) and never
cutting a value. A cell without spaces (a number, a name) is never shortened or split;
text with spaces wraps within its column; so a table fits an 80-column terminal and a
pipe gets plain rows instead of ``4.718e…``."""

from __future__ import annotations

from rich import box
from rich.table import Table


class CompactTable(Table):
    def __init__(self, *args, **kwargs):
        for key, value in (("box", box.SIMPLE_HEAD), ("pad_edge", False), ("show_edge", False),
                           ("collapse_padding", True), ("padding", (0, 0, 0, 0)),
                           ("title_justify", "left")):
            kwargs.setdefault(key, value)
        super().__init__(*args, **kwargs)

    def add_column(self, header="", *args, **kwargs):
        kwargs.setdefault("overflow", "fold")
        kwargs["no_wrap"] = True  # until a cell with a space makes it a text column
        super().add_column(header, *args, **kwargs)
        self.columns[-1].min_width = max((len(w) for w in str(header).split()), default=0)

    def add_row(self, *cells, **kwargs):
        super().add_row(*cells, **kwargs)
        for column, cell in zip(self.columns, cells, strict=False):
            words = str(cell).split()
            column.min_width = max(column.min_width or 0, *(len(w) for w in words or [""]))
            if len(words) > 1:  # text: rich may wrap it at its spaces to fit the width
                column.no_wrap = False
