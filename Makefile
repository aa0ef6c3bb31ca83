# Two commands do everything on a fresh machine with Python 3.11, 3.12 or 3.13 and pip:
#   make demo   set up, simulate the paper's vehicle (2013-2014) and run the whole pipeline
#   make test   set up and run the test suite
.PHONY: demo test setup
demo:
	bash scripts/demo.sh
test:
	bash scripts/test.sh
setup:
	bash scripts/setup.sh
