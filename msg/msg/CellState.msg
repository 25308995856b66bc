# What has really been packed in this episode: the single source of truth the policy restores from.
# Published latched (transient local) by the cell orchestrator after every change.

std_msgs/Header header
uint32 episode                 # episode number of the run, 0-based
uint32 revision                # increases by one per published change within the run
int32 open_container           # index of the container that takes boxes now (multi-last: the last one)
int32 containers_opened        # containers opened so far (open_container + 1 in multi-last)
PlacedBox[] placements         # every placement of the episode, in pick order
bool done                      # the episode is over
string status                  # 'running', 'done', 'stuck: <why>'
