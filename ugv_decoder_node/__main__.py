import sys

from ugv_decoder_node.node import main

sys.exit(main())
