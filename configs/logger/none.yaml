# No experiment logging (the default): make_logger returns a logger whose methods do nothing.
kind: none
