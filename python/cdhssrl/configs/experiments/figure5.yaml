name: figure5
kind: figure
title: "Figure 5: comparison on the four benchmarks (Table 1)"
from: table1
figure: {type: bars, metrics: [SR, CR, EC]}
