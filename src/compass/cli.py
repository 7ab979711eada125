def main() -> int:
    """CLI entry point."""
    return 0
