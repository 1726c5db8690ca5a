"""Serial driver and board emulator for the underactuated arm prototype (see PROTOCOL.md)."""
