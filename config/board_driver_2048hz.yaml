# board_driver at the thesis sample time, 1/2048 s: 2048 board frames per second need at
# least 204800 baud, so 230400 baud (88.9 % board->host, 80.0 % host->board).
# Use on top of board_driver.yaml: --params-file board_driver.yaml --params-file this file.
board_driver:
  ros__parameters:
    baud: 230400
    stream_rate: 2048.0
