# One hop of a communication channel (docs/design.md §2): the (h, c) that the sender's LSTM cell produced
# on `channel`, sent to the next robot of that channel's chain, on robot_<receiver>/fcmnet/inbox.
# Real-valued models fill h and c (H floats each); binarized models fill bits instead (the encoded
# message, LSB-first, ceil(bits/8) bytes: 3 bytes for 20 bits).
std_msgs/Header header
uint64 episode
uint32 step
uint8 channel        # 0..n-1
uint16 sender        # robot index of the sending cell; checked against the publishing node
uint16 receiver      # robot index of the receiving cell
uint8 position       # chain position of the receiving cell, 1..n-1
float32[] h
float32[] c
uint8[] bits
# The run the sender follows (the world's announced run nonce; docs/security.md, "Runs"): a
# receiver drops a tagged message of another run (dropped_other_run in fcmnet/PolicyStep).
uint64 run_nonce
# Authentication tag (docs/security.md): crypto_auth (HMAC-SHA512-256) under the team key of every
# field above except the header (fcmnet/core/team_auth.h encodeChainMessage), 32 bytes; empty when
# the sender has no team key (~team_key_file).
uint8[] mac
