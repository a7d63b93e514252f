"""The design explorer (`fascdf explore`) and the live view of a run (`fascdf run --monitor`).

Both are one page served by the standard library's HTTP server (fascdf.explore.web) on
127.0.0.1, with plotly.js served from the installed plotly package: nothing comes from a
CDN, nothing is downloaded at run time. The page sends parameter values; the server types
and checks them as `--set` does and evaluates nothing but the scenario's own expressions.
"""
