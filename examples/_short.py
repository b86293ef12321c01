"""Shared by the examples: ``--short`` runs a seconds-long version (the tests use it)."""
import argparse


def parser(doc: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=doc.strip().splitlines()[0])
    ap.add_argument("--short", action="store_true", help="a few seconds' version, to check the wiring")
    return ap
