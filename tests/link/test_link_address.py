"""Address strings: every accepted form, and clear errors naming the address."""

import pytest

from mavhil.errors import LinkError
from mavhil.link import open_link, parse_address


@pytest.mark.parametrize("text, kind, host, port", [
    ("udpin:127.0.0.1:14540", "udpin", "127.0.0.1", 14540),
    ("udpout:127.0.0.1:14550", "udpout", "127.0.0.1", 14550),
    ("udp:0.0.0.0:14550", "udpin", "0.0.0.0", 14550),
    ("tcp:localhost:5760", "tcp", "localhost", 5760),
    ("tcpin:127.0.0.1:0", "tcpin", "127.0.0.1", 0),
    ("UDPOUT:10.0.0.2:1", "udpout", "10.0.0.2", 1),
])
def test_socket_forms(text, kind, host, port):
    a = parse_address(text)
    assert (a.kind, a.host, a.port, a.text) == (kind, host, port, text)


@pytest.mark.parametrize("text, device, baud", [
    ("/dev/ttyUSB0,57600", "/dev/ttyUSB0", 57600),
    ("/dev/serial/by-id/usb-Foo:1.0-port0,57600", "/dev/serial/by-id/usb-Foo:1.0-port0", 57600),
    ("/dev/serial/by-path/pci-0000:00:14.0-usb-0:2:1.0,115200",
     "/dev/serial/by-path/pci-0000:00:14.0-usb-0:2:1.0", 115200),
    ("/tmp/odd,name,921600", "/tmp/odd,name", 921600),
])
def test_serial_forms_with_colons(text, device, baud):
    a = parse_address(text)
    assert a.is_serial and (a.device, a.baud) == (device, baud)


@pytest.mark.parametrize("text", [
    "", "udpin:", "udpin:127.0.0.1", "udpin:127.0.0.1:abc", "udpout:127.0.0.1:0",
    "udpout:127.0.0.1:70000", "tcp::5760", "/dev/ttyUSB0", "/dev/ttyUSB0,fast",
    "/dev/ttyUSB0,0", "udpin:[::1]:14550",
])
def test_bad_strings_raise_link_error_naming_the_address(text):
    with pytest.raises(LinkError) as e:
        parse_address(text)
    assert e.value.address == text
    assert text in str(e.value)


def test_missing_serial_device_names_the_address(tmp_path):
    addr = f"{tmp_path}/usb-Foo:1.0-port0,57600"
    with pytest.raises(LinkError, match="no such serial device") as e:
        open_link(addr, source_system=1, source_component=1)
    assert e.value.address == addr


def test_unresolvable_host_is_a_link_error():
    with pytest.raises(LinkError, match="resolve"):
        open_link("udpout:no-such-host.invalid:14550", source_system=1, source_component=1)


def test_refused_tcp_connect_is_a_link_error():
    import socket
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()   # nothing listens there now
    with pytest.raises(LinkError, match="cannot connect") as e:
        open_link(f"tcp:127.0.0.1:{port}", source_system=1, source_component=1)
    assert e.value.address == f"tcp:127.0.0.1:{port}"


def test_port_in_use_is_a_link_error(closing):
    a = open_link("tcpin:127.0.0.1:0", source_system=1, source_component=1)
    closing(a)
    port = a.local_address[1]
    with pytest.raises(LinkError, match="cannot listen"):
        b = open_link(f"tcpin:127.0.0.1:{port}", source_system=1, source_component=1)
        closing(b)
