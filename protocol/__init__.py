"""Sans-IO codec for the RCRS kernel protocol (rcrs-server 2.x, protobuf transport)."""
