"""Evidence code: the cases, runners and pass criteria behind the reports in docs/.

Each module holds one report's cases and criteria, written once and used by the tests
and by the thin CLI in ``scripts/`` that renders the report.
"""
