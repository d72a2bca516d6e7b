"""Campaigns: many batched runs over currents, faults and layouts (Dask), with a polar success chart.

    campaign.py   the campaign file, the runner (`python -m console.campaign`, `tugswarm campaign`), the report
"""
