"""Command-line interface: click wiring only, one thin module per command."""
