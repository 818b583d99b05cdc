"""Parts of ``jaxrtg demo``: one module per capability, each defining

    ORDER: int                       # position in the demo (lower first)
    def run(out: pathlib.Path) -> list[dict]   # rows for the summary table

A row is ``{"part": ..., "what": ..., "file": ...}`` plus any figures worth showing. Parts are
discovered, so each room adds its demo by adding a module here.
"""
