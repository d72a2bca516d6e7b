"""Campaigns: many batched runs over currents, faults and layouts (Dask), with a polar success chart.

    campaign.py   the public face (`python -m console.campaign`, `tugswarm campaign`): the names below
    spec.py       the campaign file: PARAMETERS, Campaign, parse_campaign / load_campaign, each run's scenario
    run.py        run_chunk (engine.batch), the output directory (Store, resumable), run_campaign (local, Dask)
    summary.py    summarize, summary_text, write_summary
    plots.py      the polar success chart per facet, make_plots
    export.py     export_row (a row as a scenario file) and toml_dumps, the console's one TOML writer
    bench.py      the campaign benchmark
    cli.py        the command line
"""
