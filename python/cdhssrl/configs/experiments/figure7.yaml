name: figure7
kind: figure
title: "Figure 7: mode sequences"
from: table2
figure: {type: modes, condition: "task=multi_transition", episode: 0}
