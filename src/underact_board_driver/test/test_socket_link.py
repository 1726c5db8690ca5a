"""The Unix socket link: board_emulator --socket on the board's side (SocketEndpoint), the
driver's SerialPort on the host's side, with no emulator process: the two ends in one test.

Nothing here waits on the wall clock for a verdict: every read waits until the bytes it
checks have come (up to a generous ceiling)."""
import os
import socket
import time

import pytest

from underact_board_driver.emulator.endpoints import SocketEndpoint, UsageError
from underact_board_driver.port import PortLost, SerialPort

pytestmark = pytest.mark.pty


def read_until(read, n, ceiling=10.0):
    """Bytes from `read(wait)` until there are n of them (or the ceiling passes)."""
    got = b""
    end = time.monotonic() + ceiling
    while len(got) < n and time.monotonic() < end:
        got += read(0.05)
    return got


def accepted(endpoint, ceiling=10.0):
    end = time.monotonic() + ceiling
    while endpoint.host is None and time.monotonic() < end:
        endpoint.read(0.05)
    return endpoint.host is not None


def opened_port(board, write_timeout=0.5):
    """The driver's port on the board's socket, open (not yet accepted by the board)."""
    port = SerialPort(board.path, 230400, write_timeout=write_timeout)
    port.open()
    return port


@pytest.fixture
def board(tmp_path):
    endpoint = SocketEndpoint(str(tmp_path / "board.sock"))
    endpoint.open()
    yield endpoint
    endpoint.close()


def test_bytes_go_both_ways_and_a_second_host_is_hung_up_on(board):
    port = opened_port(board)
    try:
        assert accepted(board)
        port.write(b"host frame")
        assert read_until(board.read, 10) == b"host frame"
        board.write(b"board frame")
        assert read_until(port.read, 11) == b"board frame"
        # the device is taken: a second driver is hung up on, and the first one keeps it
        other = opened_port(board)
        try:
            def other_read(wait):
                assert board.read(0.01) == b""      # the board looks at its socket meanwhile
                return other.read(wait)
            with pytest.raises(PortLost, match="disconnected"):
                read_until(other_read, 1)
        finally:
            other.close()
        board.write(b"still yours")
        assert read_until(port.read, 11) == b"still yours"
    finally:
        port.close()


def test_the_board_listens_again_after_the_host_hangs_up(board):
    port = opened_port(board)
    assert accepted(board)
    port.close()
    end = time.monotonic() + 10
    while board.host is not None and time.monotonic() < end:
        board.read(0.05)
    assert board.host is None
    board.write(b"nobody")                  # a wire nobody listens to: no error
    port.open()                             # the driver reconnects, as to a pty it opens again
    try:
        assert accepted(board)
        port.write(b"again")
        assert read_until(board.read, 5) == b"again"
    finally:
        port.close()


def test_what_a_host_wrote_before_closing_reaches_the_board_even_after_a_failed_write(board):
    """A driver's last act is its duty-0 shutdown: written, then the port closed, with the
    board's next sample unread.  The board's next write then fails (EPIPE); the shutdown must
    still be read, as bytes on a wire still arrive (it was lost once: the board hung up on
    the failed write and threw the bytes away)."""
    port = opened_port(board)
    assert accepted(board)
    board.write(b"sample")                  # the host never reads this one
    port.send_and_close(b"shutdown")
    end = time.monotonic() + 10
    failed = False
    while not failed and time.monotonic() < end:     # until the host's end is surely gone
        try:
            board.host.send(b"x")
        except OSError:
            failed = True
    assert failed
    board.write(b"next sample")             # to nobody: no error, and the host's bytes stay
    assert read_until(board.read, 8) == b"shutdown"
    while board.host is not None and time.monotonic() < end:
        board.read(0.05)
    assert board.host is None               # then it hangs up, and listens again


def test_the_host_loses_the_port_when_the_board_goes_away(board):
    port = opened_port(board)
    try:
        assert accepted(board)
        board.close()                       # disconnect: hung up, the socket file removed
        assert not os.path.exists(board.path)
        with pytest.raises(PortLost, match="disconnected"):
            read_until(port.read, 1)
        port.close()
        with pytest.raises(PortLost, match="cannot open"):
            port.open()
    finally:
        port.close()


def test_a_write_the_board_does_not_take_times_out_and_is_counted(board):
    port = opened_port(board, write_timeout=0.05)
    try:
        assert accepted(board)
        # the board reads nothing: the socket's buffers fill, then a frame cannot be written
        chunk = bytes(65536)
        for _ in range(200):
            port.write(chunk)
            if port.write_timeouts:
                break
        assert port.write_timeouts >= 1
    finally:
        port.close()


def test_a_socket_path_that_cannot_be_used_is_one_line(tmp_path):
    with pytest.raises(UsageError, match="does not exist"):
        SocketEndpoint(str(tmp_path / "no_dir" / "board.sock")).open()
    plain = tmp_path / "a_file"
    plain.write_text("keep me")
    with pytest.raises(UsageError, match="is not a socket; refusing to replace it"):
        SocketEndpoint(str(plain)).open()
    assert plain.read_text() == "keep me"
    # a socket left by an emulator that was killed is replaced
    stale = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    stale.bind(str(tmp_path / "stale.sock"))
    stale.close()
    endpoint = SocketEndpoint(str(tmp_path / "stale.sock"))
    endpoint.open()
    endpoint.close()
    assert not os.path.exists(tmp_path / "stale.sock")
