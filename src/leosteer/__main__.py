from leosteer.cli import main

main()
