"""Every test process: Ctrl-C deliverable to the processes the tests start, and the shipped DDS profile.

A shell without job control starts a background command (``make test &``, ``nohup .ci/run &``) with
SIGINT ignored, and an ignored signal stays ignored across exec: every `cnc run`, node and replay the
tests start would then ignore the SIGINT the Ctrl-C tests send (seen: `cnc run` ran to its end and
exited 0, a replay ran on for ever). The tests are about what Ctrl-C does, so the default disposition
comes back here; children exec'd from a Python handler get SIG_DFL, and their Python its
KeyboardInterrupt.

The tests' own participants (a witness, an injector, a node played by the test) use the FastDDS profile
every node and `cnc run` use (``cnc_ros.process.use_the_shipped_dds_profile``): with FastDDS's 5 initial
announcements, a test participant made before the graph's nodes was matched by them only at its next
periodic announcement, 3 s later, after the graph had started (a clean-clone CI run's injector had not
been matched when the plant's first tick came).
"""

import signal

from cnc_ros.process import use_the_shipped_dds_profile

use_the_shipped_dds_profile()  # FastDDS reads it when this process makes its first participant

if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
