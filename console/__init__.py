"""Tugswarm application."""
