# A versioned set of weights, published (latched) by trainer_node on fcmnet/weights and followed by
# policy nodes (~weights_topic). `data` holds the bytes of a weight file (safetensors, see
# include/fcmnet/core/weights_file.h: it carries the ModelConfig and its own CRC); `crc32` is the
# CRC-32 (zlib) of `data`, checked before parsing.
std_msgs/Header header   # stamp: wall-clock time of publication (also under /use_sim_time)
uint32 version     # 1 = the run's initial weights, k + 1 after update k (resumed runs keep counting)
uint32 crc32
uint8[] data
# For rollout workers (robots need none of these):
string train_options       # the trainer's effective options (YAML) the workers collect with
float64 success_radius_m   # the training arenas' success radius now (curriculum) [m]
float32[] critic           # the trainer's exact critic parameters (with ppo.critic_time_input the
                           # weight file's critic is a stand-in)
uint8[] value_norm         # the value normaliser's state (ValueNormalizer::saveState); empty: off
uint8[] training_mac       # trainer with a training key: tag for the workers over (run, team
                           # namespace, version, crc32, data and the four fields above); else empty
