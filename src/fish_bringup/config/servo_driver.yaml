/**:
  ros__parameters:
    port: /dev/ttyACM0        # `fish up --port PATH` or `--port emulator` overrides it
    protocol: maestro
    baud: 115200
    command_timeout: 0.5
    on_timeout: hold
