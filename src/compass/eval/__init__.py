"""Closed-loop evaluation, benchmark tables and plots."""
