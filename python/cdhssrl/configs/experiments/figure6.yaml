name: figure6
kind: figure
title: "Figure 6: trajectories coloured by mode"
from: table2
figure: {type: trajectories, condition: "task=multi_transition", episode: 0}
