name: figure8
kind: figure
title: "Figure 8: ablation impact (Table 3), change from the full method"
from: table3
figure: {type: ablation, baseline: cdhssrl, metrics: [SR, CR, SVR, SSI, CTS]}
